//! `skillfield-skill-service`: see the library.
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "skillfield-skill-service",
    version,
    about = "One trained skill on the bus"
)]
struct Cli {
    #[command(flatten)]
    args: skillfield_skill_service::Args,
}

fn main() -> anyhow::Result<()> {
    skillfield_system::init_logging("skill");
    skillfield_skill_service::run(&Cli::parse().args)
}
