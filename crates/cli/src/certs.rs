//! `skillfield certs`: the bridge's certificate authority and host certificates
//! (`skillfield_bridge::certs` does the work).

use std::path::PathBuf;

/// `skillfield certs`.
#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// What to make.
    #[command(subcommand)]
    pub cmd: CertsCommand,
}

/// The `certs` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum CertsCommand {
    /// Make a certificate authority: `DIR/ca.pem` (give it to every host) and `DIR/ca.key`
    /// (0600; keep it on one machine). Refuses to overwrite an existing one.
    Init {
        /// The folder to write to.
        #[arg(long)]
        out: PathBuf,
        /// Days the CA is valid.
        #[arg(long, default_value_t = 3650)]
        days: i64,
    },
    /// Sign a certificate for host NAME with the CA in `--ca`: `OUT/NAME.pem` and
    /// `OUT/NAME.key` (0600). NAME is the host's name on the bridge.
    Issue {
        /// The CA's folder (`ca.pem`, `ca.key`).
        #[arg(long)]
        ca: PathBuf,
        /// The host's name: the certificate's common name.
        #[arg(long)]
        host: String,
        /// The folder to write to.
        #[arg(long)]
        out: PathBuf,
        /// Days the certificate is valid (negative: one that has already expired, for tests).
        #[arg(long, default_value_t = 365, allow_negative_numbers = true)]
        days: i64,
    },
}

/// Runs `skillfield certs`, saying what it wrote on `out`.
pub fn certs(a: &CertsArgs, out: &mut impl std::io::Write) -> anyhow::Result<()> {
    use skillfield_bridge::certs;
    let (cert, key) = match &a.cmd {
        CertsCommand::Init { out, days } => certs::init(out, *days)?,
        CertsCommand::Issue {
            ca,
            host,
            out,
            days,
        } => certs::issue(ca, host, out, *days)?,
    };
    writeln!(out, "wrote {} and {} (0600)", cert.display(), key.display())?;
    Ok(())
}
