//! `skillfield-arbiter`: see the library.
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "skillfield-arbiter",
    version,
    about = "Superposes skill responses and drives the joints"
)]
struct Cli {
    #[command(flatten)]
    args: skillfield_arbiter::Args,
}

fn main() -> anyhow::Result<()> {
    skillfield_system::init_logging("arbiter");
    skillfield_arbiter::run(&Cli::parse().args)
}
