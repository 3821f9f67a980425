//! Fuzzes every reader of outside input (see `depthfuse::fuzz`):
//!
//!     cargo run --release --features fuzz --example fuzz -- --iters 10000 [--seed 1] [--only png8,checkpoint] [--out fuzz-out]
//!     cargo run --release --features fuzz --example fuzz -- --replay fuzz-out/crashes/TARGET-ITER
//!
//! Prints a table per target and writes `OUT/report.json`; inputs that gave a finding are saved
//! under `OUT/crashes/`. Exits non-zero when there is a finding.

use depthfuse::fuzz::{Options, PeakAlloc, run};

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn main() -> anyhow::Result<()> {
    let mut opts = Options {
        iters: 1000,
        seed: 1,
        only: None,
        crash_dir: None,
    };
    let mut out = std::path::PathBuf::from("fuzz-out");
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || {
            args.next()
                .ok_or_else(|| anyhow::anyhow!("{flag} needs a value"))
        };
        match flag.as_str() {
            "--iters" => opts.iters = value()?.parse()?,
            "--seed" => opts.seed = value()?.parse()?,
            "--only" => opts.only = Some(value()?.split(',').map(str::to_string).collect()),
            "--out" => out = value()?.into(),
            "--replay" => {
                // --replay OUT/crashes/TARGET-ITER: that input again, with a backtrace.
                let dir = std::path::PathBuf::from(value()?);
                let name = dir
                    .file_name()
                    .and_then(|n| n.to_str())
                    .and_then(|n| n.rsplit_once('-'))
                    .map(|(t, _)| t.to_string())
                    .ok_or_else(|| {
                        anyhow::anyhow!("--replay takes a crashes/TARGET-ITER folder")
                    })?;
                println!("{:?}", depthfuse::fuzz::replay(&name, &dir)?);
                return Ok(());
            }
            other => anyhow::bail!(
                "unknown flag {other} (--iters N --seed S --only T,.. --out DIR | --replay DIR)"
            ),
        }
    }
    opts.crash_dir = Some(out.join("crashes"));
    let bar = depthfuse::ui::progress_bar(true, 0, "fuzz");
    let report = run(&opts, &|target| {
        bar.set_message(target.to_string());
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    print!("{}", report.table());
    for t in &report.targets {
        if let Some(why) = &t.first_seed_rejected {
            println!(
                "{}: its first seed, a valid input, was refused: {why}",
                t.name
            );
        }
        for f in &t.findings {
            println!("{} #{}: {}", t.name, f.iter, f.problem);
        }
    }
    std::fs::create_dir_all(&out)?;
    depthfuse::core::image::write_atomic(
        &out.join("report.json"),
        &serde_json::to_vec_pretty(&report)?,
    )?;
    if report.findings() > 0 {
        anyhow::bail!(
            "{} findings (inputs saved under {})",
            report.findings(),
            out.join("crashes").display()
        );
    }
    Ok(())
}
