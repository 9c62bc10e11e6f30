//! `skillfield-simulator`: see the library.
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "skillfield-simulator",
    version,
    about = "The robot simulator process"
)]
struct Cli {
    #[command(flatten)]
    args: skillfield_simulator::Args,
}

fn main() -> anyhow::Result<()> {
    skillfield_system::init_logging("simulator");
    skillfield_simulator::run(&Cli::parse().args)
}
