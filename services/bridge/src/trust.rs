//! Who may talk to the bridge: mutual TLS (the zenoh configuration of a `tls/` link), the
//! rule that a bridge listening beyond loopback without TLS does not start, and which host
//! may publish which topics (`--allow HOST=TOPIC,...`).
//!
//! Over TLS the host of a message is the common name of the certificate of the link it came
//! over: every bridge puts its messages under `skillfield/<domain>/<host>/...`, and zenoh's
//! access control (configured here) lets a peer whose certificate names host `H` put only
//! under `skillfield/<domain>/H/**`, for the hosts named by `--allow`. So the host segment of
//! a key that arrives is the certificate's, and the bridge checks it against the table.

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// One `--allow HOST=TOPIC,...`: host `host` may publish the topics matching `topics`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Allow {
    /// The host: a certificate's common name (over TLS) or a bridge's `--host`.
    pub host: String,
    /// Topic patterns over the bus's service names (`state`, `skills/*/response`,
    /// `bridge/left/*`): `*` is one segment, `**` any number of them.
    pub topics: Vec<String>,
}

impl std::str::FromStr for Allow {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (host, topics) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: write HOST=TOPIC[,TOPIC...]"))?;
        crate::certs::check_host(host).map_err(|e| e.to_string())?;
        let topics: Vec<String> = topics.split(',').map(|t| t.trim().to_string()).collect();
        for t in &topics {
            check_pattern(t)?;
        }
        Ok(Self {
            host: host.to_string(),
            topics,
        })
    }
}

impl std::fmt::Display for Allow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}={}", self.host, self.topics.join(","))
    }
}

/// Checks a topic pattern ([`skillfield_system::check_topic_pattern`]).
pub fn check_pattern(p: &str) -> Result<(), String> {
    skillfield_system::check_topic_pattern(p).map_err(|e| format!("topic pattern {e}"))
}

/// Whether service `service` (e.g. `skills/reach/response`) matches pattern `p`.
pub fn matches(p: &str, service: &str) -> bool {
    fn go(p: &[&str], s: &[&str]) -> bool {
        match (p.first(), s.first()) {
            (None, None) => true,
            (Some(&"**"), _) => go(&p[1..], s) || (!s.is_empty() && go(p, &s[1..])),
            (Some(&a), Some(&b)) => (a == "*" || a == b) && go(&p[1..], &s[1..]),
            _ => false,
        }
    }
    let p: Vec<&str> = p.split('/').collect();
    let s: Vec<&str> = service.split('/').collect();
    go(&p, &s)
}

/// The permissions table: `None` lets every host publish every topic (the default without
/// `--allow`, and only allowed without TLS).
#[derive(Debug, Clone, Default)]
pub struct Permissions(pub Option<Vec<Allow>>);

impl Permissions {
    /// Whether host `host` may publish on service `service`.
    pub fn may(&self, host: &str, service: &str) -> bool {
        match &self.0 {
            None => true,
            Some(rules) => rules
                .iter()
                .filter(|r| r.host == host)
                .any(|r| r.topics.iter().any(|p| matches(p, service))),
        }
    }

    /// The hosts named, each once.
    pub fn hosts(&self) -> Vec<&str> {
        let mut h: Vec<&str> = self.0.iter().flatten().map(|r| r.host.as_str()).collect();
        h.sort_unstable();
        h.dedup();
        h
    }
}

/// The TLS files of a bridge.
#[derive(Debug, Clone)]
pub struct Tls {
    /// The CA a peer's certificate must be signed by.
    pub ca: PathBuf,
    /// This host's certificate.
    pub cert: PathBuf,
    /// Its key.
    pub key: PathBuf,
}

impl Tls {
    /// The TLS settings of `--tls-ca`, `--tls-cert`, `--tls-key`: all three or none.
    pub fn from_args(
        ca: Option<&Path>,
        cert: Option<&Path>,
        key: Option<&Path>,
    ) -> Result<Option<Self>> {
        match (ca, cert, key) {
            (None, None, None) => Ok(None),
            (Some(ca), Some(cert), Some(key)) => {
                let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
                let t = Self {
                    ca: abs(ca),
                    cert: abs(cert),
                    key: abs(key),
                };
                // Clear errors naming the file before zenoh's own.
                crate::certs::common_name(&t.ca)?;
                crate::certs::check_pair(&t.cert, &t.key)?;
                Ok(Some(t))
            }
            _ => bail!("TLS needs all of --tls-ca, --tls-cert and --tls-key"),
        }
    }

    /// The host its certificate names.
    pub fn host(&self) -> Result<String> {
        Ok(crate::certs::common_name(&self.cert)?)
    }
}

/// Whether the address of endpoint `e` (`tcp/ADDR:PORT`, `tls/[ADDR]:PORT`, maybe with
/// `?metadata` or `#config`) is a loopback address (or `localhost`).
pub fn is_loopback(e: &str) -> bool {
    let addr = address(e);
    let addr = addr.split(['?', '#']).next().unwrap_or(addr);
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// Endpoint `e` without its protocol (`127.0.0.1:7447` of `tcp/127.0.0.1:7447`).
fn address(e: &str) -> &str {
    e.split_once('/').map_or(e, |(_, a)| a)
}

/// The protocol of endpoint `e` (`tcp`, `tls`, ...).
pub(crate) fn protocol(e: &str) -> &str {
    e.split_once('/').map_or("", |(p, _)| p)
}

/// Checks the endpoints against the TLS settings, before anything binds: with TLS every
/// endpoint is `quic/` or `tls/`; without it there is none, and a `tcp/` listener beyond
/// loopback needs `insecure`.
pub fn check_endpoints(
    listen: &[String],
    connect: &[String],
    tls: bool,
    insecure: bool,
) -> Result<()> {
    for e in listen.iter().chain(connect) {
        match (protocol(e), tls) {
            ("quic" | "tls", true) | ("tcp", false) => {}
            (p @ ("quic" | "tls"), false) => {
                bail!("`{e}`: a {p}/ endpoint needs --tls-ca, --tls-cert and --tls-key")
            }
            ("tcp", true) => bail!(
                "`{e}`: with TLS every endpoint is quic/ or tls/ (a tcp/ link would carry no certificate)"
            ),
            (p, _) => bail!("`{e}`: protocol `{p}` is not built (tcp/, quic/ and tls/ are)"),
        }
    }
    if !tls
        && !insecure
        && let Some(e) = listen.iter().find(|e| !is_loopback(e))
    {
        bail!(
            "refusing to listen on `{e}` without TLS: anyone who reaches it could read \
                 every topic and move the arm. Use quic/ with --tls-ca, --tls-cert and \
                 --tls-key, listen on 127.0.0.1, or pass --insecure on a network you trust"
        );
    }
    Ok(())
}

/// Refuses a `tls/` endpoint unless `unsound_tls`: zenoh 1.10's TLS link drives one rustls
/// connection from its reading and its writing task at once (eclipse-zenoh/zenoh#2557, open),
/// and a bridge carries traffic both ways, so it meets the race: here a bridge on it died with
/// a memory error in one of two benchmark runs and in one of seven runs of a test's closed loop.
/// `quic/` takes the same certificates and keeps the two directions apart. Returns the
/// `tls/` endpoint taken with `unsound_tls`, if any (the bridge warns of it).
pub fn check_tls_link<'a>(
    listen: &'a [String],
    connect: &'a [String],
    unsound_tls: bool,
) -> Result<Option<&'a str>> {
    let Some(e) = listen.iter().chain(connect).find(|e| protocol(e) == "tls") else {
        return Ok(None);
    };
    if !unsound_tls {
        let quic = format!("quic/{}", address(e));
        bail!(
            "`{e}`: zenoh 1.10's tls/ link is unsound (eclipse-zenoh/zenoh#2557: it reads and \
             writes one TLS connection from two tasks at once) and a bridge on it can crash with \
             a memory error under traffic. Use `{quic}` (the same certificates; open the UDP \
             port), or pass --unsound-tls (`unsound_tls = true` in [bridge]) to take that risk"
        );
    }
    Ok(Some(e))
}

/// The zenoh access control of a TLS bridge in `domain`: a peer may declare and query
/// anything and receives everything, but may put only under its own certificate's host
/// (`skillfield/<domain>/<host>/**`), and only the hosts in `hosts` may put at all.
pub fn acl_json(domain: &str, hosts: &[&str]) -> String {
    use serde_json::json;
    let mut rules = vec![
        json!({
            "id": "declare",
            "messages": ["declare_subscriber", "declare_queryable", "query", "reply",
                         "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
            "flows": ["egress", "ingress"],
            "permission": "allow",
            "key_exprs": ["**"],
        }),
        json!({
            "id": "out",
            "messages": ["put", "delete"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        }),
    ];
    let mut subjects = vec![json!({ "id": "everyone" })];
    let mut policies = vec![json!({ "rules": ["declare", "out"], "subjects": ["everyone"] })];
    for (i, h) in hosts.iter().enumerate() {
        rules.push(json!({
            "id": format!("in{i}"),
            "messages": ["put"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [format!("skillfield/{domain}/{h}/**")],
        }));
        subjects.push(json!({ "id": format!("host{i}"), "cert_common_names": [h] }));
        policies.push(json!({ "rules": [format!("in{i}")], "subjects": [format!("host{i}")] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_match_segments() {
        assert!(matches("skills/*/response", "skills/reach/response"));
        assert!(!matches("skills/*/response", "skills/reach/info"));
        assert!(matches("skills/**", "skills/reach/info"));
        assert!(matches("**", "state"));
        assert!(matches("tasks/request", "tasks/request"));
        assert!(!matches("tasks", "tasks/request"));
        assert!(!matches("state", "command"));
        assert!(check_pattern("skills//x").is_err());
        assert!(check_pattern("ski*").is_err());
    }

    #[test]
    fn the_table_says_who_may_publish_what() {
        let p = Permissions(Some(vec![
            "ws-1=skills/**,tasks/request,bridge/**".parse().unwrap(),
            "robot=**".parse().unwrap(),
        ]));
        assert!(p.may("ws-1", "skills/reach/response"));
        assert!(p.may("ws-1", "tasks/request"));
        assert!(!p.may("ws-1", "command"));
        assert!(!p.may("ws-1", "state"));
        assert!(p.may("robot", "command"));
        assert!(!p.may("ws-2", "skills/reach/response"));
        assert!(Permissions(None).may("anyone", "command"));
        assert_eq!(p.hosts(), vec!["robot", "ws-1"]);
        assert!("ws-1".parse::<Allow>().is_err());
        assert!("a/b=state".parse::<Allow>().is_err());
    }

    #[test]
    fn listening_beyond_loopback_without_tls_is_refused() {
        let v = |s: &str| vec![s.to_string()];
        assert!(is_loopback("tcp/127.0.0.1:7447"));
        assert!(is_loopback("tcp/[::1]:7447"));
        assert!(is_loopback("tcp/localhost:7447"));
        assert!(!is_loopback("tcp/0.0.0.0:7447"));
        assert!(!is_loopback("tcp/10.0.0.1:7447"));
        let e = check_endpoints(&v("tcp/0.0.0.0:7447"), &[], false, false).unwrap_err();
        assert!(e.to_string().contains("tcp/0.0.0.0:7447") && e.to_string().contains("--insecure"));
        check_endpoints(&v("tcp/0.0.0.0:7447"), &[], false, true).unwrap();
        check_endpoints(
            &v("tcp/127.0.0.1:7447"),
            &v("tcp/10.0.0.1:7447"),
            false,
            false,
        )
        .unwrap();
        check_endpoints(&v("tls/0.0.0.0:7447"), &[], true, false).unwrap();
        assert!(check_endpoints(&v("tls/0.0.0.0:7447"), &[], false, false).is_err());
        // A tls/ link only when asked for, in either direction; the error names the quic/
        // endpoint to use instead and the flag.
        let e = check_tls_link(&v("tls/0.0.0.0:7447"), &[], false).unwrap_err();
        let e = e.to_string();
        assert!(
            e.contains("`quic/0.0.0.0:7447`") && e.contains("--unsound-tls"),
            "{e}"
        );
        assert!(check_tls_link(&[], &v("tls/10.0.0.2:7447"), false).is_err());
        check_tls_link(&v("tls/0.0.0.0:7447"), &v("tls/10.0.0.2:7447"), true).unwrap();
        check_tls_link(&v("quic/0.0.0.0:7447"), &v("tcp/127.0.0.1:7447"), false).unwrap();
        check_endpoints(
            &v("quic/0.0.0.0:7447"),
            &v("quic/10.0.0.2:7447"),
            true,
            false,
        )
        .unwrap();
        let e = check_endpoints(&v("quic/0.0.0.0:7447"), &[], false, true).unwrap_err();
        assert!(e.to_string().contains("--tls-ca"), "{e}");
        assert!(check_endpoints(&[], &v("tcp/10.0.0.1:7447"), true, false).is_err());
    }

    #[test]
    fn the_acl_binds_each_host_to_its_key_space() {
        let a: serde_json::Value = serde_json::from_str(&acl_json("lab", &["ws-1"])).unwrap();
        assert_eq!(a["rules"][2]["key_exprs"][0], "skillfield/lab/ws-1/**");
        assert_eq!(a["subjects"][1]["cert_common_names"][0], "ws-1");
        assert_eq!(a["default_permission"], "deny");
    }
}
