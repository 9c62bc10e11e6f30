//! `record`, `view` and `replay`: the running system in MCAP files and live over the Foxglove
//! WebSocket protocol (the work is done by `skillfield-recorder`).

use anyhow::Result;
use skillfield_recorder::{RecordArgs, ReplayArgs, ViewArgs};
use std::io::Write;

/// `skillfield record`.
pub fn record(args: &RecordArgs, out: &mut dyn Write) -> Result<()> {
    let r = skillfield_recorder::record(args)?;
    let messages: u64 = r.counts.values().sum();
    let mb = r.bytes as f64 / 1e6;
    writeln!(
        out,
        "recorded {messages} messages on {} topics in {:.1} s into {} ({mb:.1} MB, {:.1} MB per minute)",
        r.counts.len(),
        r.seconds,
        r.path.display(),
        if r.seconds > 0.0 {
            mb * 60.0 / r.seconds
        } else {
            0.0
        },
    )?;
    for (service, n) in &r.counts {
        writeln!(out, "  {service}: {n}")?;
    }
    Ok(())
}

/// `skillfield view`.
pub fn view(args: &ViewArgs, out: &mut dyn Write) -> Result<()> {
    let mut shown = Ok(());
    skillfield_recorder::view(args, |url| {
        shown = writeln!(
            out,
            "serving namespace `{}` at {url}\n\
             open it in Foxglove (Open connection > Foxglove WebSocket) or Lichtblick, with the layout config/foxglove/skillfield.json;\n\
             Foxglove in a browser: https://app.foxglove.dev/view?ds=foxglove-websocket&ds.url={url}\n\
             Ctrl-C stops",
            args.tap.namespace
        )
        .and_then(|()| out.flush());
    })?;
    Ok(shown?)
}

/// `skillfield replay`.
pub fn replay(args: &ReplayArgs, out: &mut dyn Write) -> Result<()> {
    let r = skillfield_recorder::replay(args)?;
    writeln!(
        out,
        "replayed {} messages on {} topics from {} into namespace `{}` in {:.1} s",
        r.messages(),
        r.counts.len(),
        args.file.display(),
        args.namespace,
        r.seconds
    )?;
    if let Some(why) = &r.truncated {
        writeln!(
            out,
            "{}: the file is truncated (a recorder that was killed?): replayed what it holds; it ends {why}",
            args.file.display()
        )?;
    }
    Ok(())
}
