//! `skillfield certs`: a small certificate authority for the bridge's mutual TLS, without
//! openssl. `init` makes the CA (`ca.pem`, `ca.key`); `issue` signs a host's certificate
//! (`NAME.pem`, `NAME.key`) whose common name is the host's name: the name the other hosts
//! know it by (see the crate's docs). Keys are ECDSA P-256 (rcgen with ring), written 0600.
//!
//! Host certificates carry the host's name as a DNS name, plus `127.0.0.1` and `::1`, but the
//! bridge does not check names against addresses (`verify_name_on_connect` off): a host is who
//! its certificate says, signed by the CA, whatever address it is reached at.

use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose, SanType,
};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use time::{Duration, OffsetDateTime};

/// What went wrong with a certificate or key file.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    /// Cannot read a file.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Cannot write a file.
    #[error("{file}: cannot write: {source}")]
    Write {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file that must not be overwritten exists.
    #[error("{0}: already exists (a new CA would orphan every certificate it signed)")]
    Exists(PathBuf),
    /// Not a PEM certificate or key, or one rcgen cannot use.
    #[error("{file}: {what}")]
    Bad {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A host name that cannot name a host (see [`check_host`]).
    #[error("host name `{0}`: use letters, digits, `.`, `-` and `_` (1 to 63 bytes)")]
    Host(String),
}

/// The CA's files in `dir`: certificate and key.
pub fn ca_files(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join("ca.pem"), dir.join("ca.key"))
}

/// Host `host`'s files in `dir`: certificate and key.
pub fn host_files(dir: &Path, host: &str) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{host}.pem")),
        dir.join(format!("{host}.key")),
    )
}

/// Checks a host name ([`skillfield_system::check_host_name`]).
pub fn check_host(host: &str) -> Result<(), CertError> {
    skillfield_system::check_host_name(host).map_err(|_| CertError::Host(host.to_string()))
}

/// Writes `text` to `path` atomically (`skillfield_skill::atomic`); `secret` files are
/// created 0600.
fn write_file(path: &Path, text: &str, secret: bool) -> Result<(), CertError> {
    let mode = if secret { 0o600 } else { 0o644 };
    skillfield_skill::atomic::write_atomic_mode(path, mode, |w| w.write_all(text.as_bytes()))
        .map_err(|source| CertError::Write {
            file: path.to_path_buf(),
            source,
        })
}

/// Creates folder `out` (and its parents).
fn create_dir(out: &Path) -> Result<(), CertError> {
    std::fs::create_dir_all(out).map_err(|source| CertError::Write {
        file: out.to_path_buf(),
        source,
    })
}

fn read(path: &Path) -> Result<String, CertError> {
    std::fs::read_to_string(path).map_err(|source| CertError::Read {
        file: path.to_path_buf(),
        source,
    })
}

fn bad(path: &Path, what: impl std::fmt::Display) -> CertError {
    CertError::Bad {
        file: path.to_path_buf(),
        what: what.to_string(),
    }
}

/// A validity window of `days` from now (negative: one that ended that long ago, a day
/// long: an expired certificate, for tests).
fn validity(p: &mut CertificateParams, days: i64) {
    let now = OffsetDateTime::now_utc();
    let end = now + Duration::days(days);
    p.not_before = now.min(end) - Duration::days(1);
    p.not_after = end;
}

/// `skillfield certs init`: a new CA in `out` (`ca.pem`, `ca.key` 0600), valid for `days`.
/// Refuses to overwrite an existing CA. Returns the files written.
pub fn init(out: &Path, days: i64) -> Result<(PathBuf, PathBuf), CertError> {
    let (cert_file, key_file) = ca_files(out);
    for f in [&cert_file, &key_file] {
        if f.exists() {
            return Err(CertError::Exists(f.clone()));
        }
    }
    create_dir(out)?;
    let key = KeyPair::generate().map_err(|e| bad(&key_file, e))?;
    let mut p = CertificateParams::default();
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, "skillfield bridge CA");
    p.distinguished_name = dn;
    p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut p, days);
    let cert = p.self_signed(&key).map_err(|e| bad(&cert_file, e))?;
    write_file(&key_file, &key.serialize_pem(), true)?;
    write_file(&cert_file, &cert.pem(), false)?;
    Ok((cert_file, key_file))
}

/// `skillfield certs issue`: a certificate for host `host` signed by the CA in `ca_dir`,
/// written to `out` (`HOST.pem`, `HOST.key` 0600), valid for `days` (negative: expired).
/// Returns the files written.
pub fn issue(
    ca_dir: &Path,
    host: &str,
    out: &Path,
    days: i64,
) -> Result<(PathBuf, PathBuf), CertError> {
    check_host(host)?;
    let (ca_cert, ca_key) = ca_files(ca_dir);
    let ca_key_pair = KeyPair::from_pem(&read(&ca_key)?).map_err(|e| bad(&ca_key, e))?;
    check_pair(&ca_cert, &ca_key)?;
    let issuer =
        Issuer::from_ca_cert_pem(&read(&ca_cert)?, ca_key_pair).map_err(|e| bad(&ca_cert, e))?;
    let (cert_file, key_file) = host_files(out, host);
    create_dir(out)?;
    let key = KeyPair::generate().map_err(|e| bad(&key_file, e))?;
    let mut p = CertificateParams::default();
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, host);
    p.distinguished_name = dn;
    p.subject_alt_names = vec![
        SanType::DnsName(host.try_into().map_err(|_| CertError::Host(host.into()))?),
        SanType::IpAddress(std::net::Ipv4Addr::LOCALHOST.into()),
        SanType::IpAddress(std::net::Ipv6Addr::LOCALHOST.into()),
    ];
    p.key_usages = vec![
        KeyUsagePurpose::DigitalSignature,
        KeyUsagePurpose::KeyEncipherment,
    ];
    // Each bridge both accepts and opens links: server and client.
    p.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    p.use_authority_key_identifier_extension = true;
    validity(&mut p, days);
    let cert = p.signed_by(&key, &issuer).map_err(|e| bad(&cert_file, e))?;
    write_file(&key_file, &key.serialize_pem(), true)?;
    write_file(&cert_file, &cert.pem(), false)?;
    Ok((cert_file, key_file))
}

/// The DER bytes of the first certificate in PEM file `path`.
fn cert_der(path: &Path) -> Result<Vec<u8>, CertError> {
    let text = read(path)?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(text.as_bytes())
        .map_err(|e| bad(path, format!("not a PEM certificate: {e}")))?;
    if pem.label != "CERTIFICATE" {
        return Err(bad(path, format!("a PEM {}, not a CERTIFICATE", pem.label)));
    }
    Ok(pem.contents)
}

/// `f` of the certificate in PEM file `path`.
fn with_cert<T>(
    path: &Path,
    f: impl FnOnce(&x509_parser::certificate::X509Certificate<'_>) -> Result<T, CertError>,
) -> Result<T, CertError> {
    let der = cert_der(path)?;
    let (_, x509) = x509_parser::parse_x509_certificate(&der)
        .map_err(|e| bad(path, format!("not an X.509 certificate: {e}")))?;
    f(&x509)
}

/// The common name of the certificate in PEM file `path` (a host's name).
pub fn common_name(path: &Path) -> Result<String, CertError> {
    with_cert(path, |x509| {
        let cn = x509
            .subject()
            .iter_common_name()
            .next()
            .and_then(|cn| cn.as_str().ok())
            .ok_or_else(|| bad(path, "the certificate has no common name"))?;
        Ok(cn.to_string())
    })
}

/// Checks that `cert` is a PEM certificate and `key` a PEM private key that belongs to it.
pub fn check_pair(cert: &Path, key: &Path) -> Result<(), CertError> {
    let public = with_cert(cert, |x509| {
        Ok(x509.public_key().subject_public_key.data.to_vec())
    })?;
    let pair = KeyPair::from_pem(&read(key)?).map_err(|e| bad(key, e))?;
    if public != pair.public_key_raw() {
        return Err(bad(
            key,
            format!("this key does not belong to {}", cert.display()),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("sf-certs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_ca_signs_hosts_and_refuses_to_be_overwritten() {
        use std::os::unix::fs::PermissionsExt as _;
        let d = scratch("ca");
        let (ca, ca_key) = init(&d, 30).unwrap();
        let mode = std::fs::metadata(&ca_key).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        assert!(matches!(init(&d, 30), Err(CertError::Exists(_))));
        let (cert, key) = issue(&d, "ws-1", &d, 30).unwrap();
        let mode = std::fs::metadata(&key).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        assert_eq!(common_name(&cert).unwrap(), "ws-1");
        check_pair(&cert, &key).unwrap();
        check_pair(&ca, &ca_key).unwrap();
        // Another host's key does not belong to this certificate.
        let (_, other_key) = issue(&d, "ws-2", &d, 30).unwrap();
        let e = check_pair(&cert, &other_key).unwrap_err().to_string();
        assert!(e.contains("does not belong"), "{e}");
        // A key is not a certificate.
        assert!(common_name(&key).is_err());
        assert!(matches!(issue(&d, "a/b", &d, 30), Err(CertError::Host(_))));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn an_expired_certificate_ended_before_now() {
        let d = scratch("expired");
        init(&d, 30).unwrap();
        let (cert, _) = issue(&d, "old", &d, -2).unwrap();
        let der = cert_der(&cert).unwrap();
        let (_, x) = x509_parser::parse_x509_certificate(&der).unwrap();
        assert!(x.validity().not_after.timestamp() < OffsetDateTime::now_utc().unix_timestamp());
        assert!(!x.validity().is_valid());
        let _ = std::fs::remove_dir_all(&d);
    }
}
