//! `rule-station flash`: put each robot's strategy table where its car's
//! firmware reads it: over zenoh to the running car processes (`rule-car`),
//! or with `--image DIR`, per robot, a flashable image for the Cortex-M4F
//! board (QEMU mps2-an386).

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use shared_proto::link::Slot;
use shared_proto::table::StrategyTable;
use sim_hal::qemu::{SLOT_ADDRESS, qemu_args};

use crate::cli::CliError;
use crate::cli::args::FlashArgs;
use crate::diagnostic::{InputError, read_text};
use crate::mission::Mission;
use crate::synthesis::strategy::plan_hash;

/// The firmware ELF: `explicit`, else `$RULE_FIRMWARE`, else the image built
/// in `firmware/` (searched from the current directory and from the
/// executable's).
pub fn firmware_path(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_owned();
    }
    if let Some(p) = std::env::var_os("RULE_FIRMWARE") {
        return PathBuf::from(p);
    }
    let rel = Path::new("firmware/target/thumbv7em-none-eabihf/release/rule-board");
    let mut candidates = vec![rel.to_owned()];
    if let Ok(exe) = std::env::current_exe() {
        // target/<profile>/rule-station -> the repository root.
        if let Some(root) = exe.parent().and_then(Path::parent).and_then(Path::parent) {
            candidates.push(root.join(rel));
        }
    }
    candidates.iter().find(|p| p.exists()).cloned().unwrap_or_else(|| rel.to_owned())
}

/// Sends each running car (`rule-car`) its table over zenoh.
fn flash_network(args: &FlashArgs) -> Result<ExitCode, CliError> {
    #[cfg(feature = "zenoh")]
    {
        use super::net;
        let mut d = net::deployment(
            &args.outdir,
            args.mission.as_deref(),
            args.task.as_deref(),
            &args.net,
        )?;
        let s = net::session(&d, &args.net)?;
        net::flash(&mut d, &s, &args.net)?;
        Ok(ExitCode::SUCCESS)
    }
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = args;
        Err(CliError::Failed(format!(
            "{} (or give --image DIR to write firmware images)",
            super::net::NO_ZENOH
        )))
    }
}

/// The `run.sh` of one robot's image. Robot names are letters, digits,
/// `_`, `-` and `.` (the mission refuses others), and the name is quoted
/// in the comment all the same.
fn run_script(robot: &str) -> String {
    let args = qemu_args(
        Path::new("rule-board.elf"),
        Path::new("slot.bin"),
        SLOT_ADDRESS,
        Some("socket,id=u0,host=127.0.0.1,port=${PORT:-4500},server=on,wait=on,nodelay=on"),
    );
    let safe: String = robot
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || "_-.".contains(c) { c } else { '?' })
        .collect();
    format!(
        "#!/bin/sh\n# Runs car '{safe}' on the emulated Cortex-M4F; its UART0 waits for the host on\n# 127.0.0.1:${{PORT:-4500}}. The flash slot (identity and table) loads at {SLOT_ADDRESS:#010x}.\n# The host speaks shared_proto::link (docs/wire-format.md). To run this board as a\n# car of a deployment, flashed by the station over its link, use instead:\n#   rule-car --name '{safe}' --mission M.toml --board qemu --firmware rule-board.elf\ncd \"$(dirname \"$0\")\" || exit 1\nexec qemu-system-arm {}\n",
        args.iter()
            .map(|a| if a.contains('$') { format!("\"{a}\"") } else { a.clone() })
            .collect::<Vec<_>>()
            .join(" ")
    )
}

/// Runs the command.
///
/// # Errors
/// Bad input (exit 2): a missing or refused table, a missing firmware.
pub fn run(args: &FlashArgs) -> Result<ExitCode, CliError> {
    let Some(image) = &args.image else {
        return flash_network(args);
    };
    let (mission_path, task_path) =
        super::net::beside(&args.outdir, args.mission.as_deref(), args.task.as_deref());
    let mission = Mission::load(&mission_path)?;
    let task_src = read_text(&task_path)?;
    let hash = plan_hash(&mission.source, &task_src);
    let firmware = firmware_path(args.firmware.as_deref());
    if !firmware.exists() {
        return Err(InputError::file(
            &firmware,
            "no firmware image here; build it with `(cd firmware && RUSTC_BOOTSTRAP=1 RUSTC=/usr/bin/rustc /usr/bin/cargo build --release)` or give --firmware",
        )
        .into());
    }
    let io = |p: &Path, e: std::io::Error| {
        CliError::Input(InputError::file(p, format!("cannot write: {e}")))
    };
    // Every table is read and checked before anything is written, and the
    // images are written into a fresh directory that then takes the place
    // of DIR: a refusal leaves the previous images as they were.
    let mut slots = Vec::new();
    for (i, r) in mission.robots.iter().enumerate() {
        let table_path = args.outdir.join(format!("{}.strat", r.name));
        let bytes = crate::diagnostic::read_capped(&table_path)?;
        // Check here what the firmware will check, so a bad image is never written.
        StrategyTable::from_bytes(&bytes).and_then(|t| t.check_owner(hash, i as u8)).map_err(
            |e| InputError::file(&table_path, format!("refused for robot {}: {e}", r.name)),
        )?;
        let mut buf = vec![0u8; shared_proto::link::SLOT_HEADER + bytes.len()];
        let slot = Slot { robot: i as u8, mission: hash, seq: 0, table: &bytes }
            .write(&mut buf)
            .ok_or_else(|| CliError::Failed("table too large for the slot".into()))?
            .to_vec();
        slots.push((r.name.as_str(), slot, bytes.len()));
    }
    let name = image.file_name().map_or("image".into(), |n| n.to_string_lossy().into_owned());
    let parent_dir = image.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent_dir).map_err(|e| io(parent_dir, e))?;
    let fresh = parent_dir.join(format!(".{name}.new-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&fresh);
    let mut report = String::new();
    let written = (|| -> Result<(), CliError> {
        for (robot, slot, table_len) in &slots {
            let dir = fresh.join(robot);
            std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
            std::fs::write(dir.join("slot.bin"), slot).map_err(|e| io(&dir, e))?;
            std::fs::copy(&firmware, dir.join("rule-board.elf")).map_err(|e| io(&dir, e))?;
            let run = dir.join("run.sh");
            std::fs::write(&run, run_script(robot)).map_err(|e| io(&run, e))?;
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o755));
            }
            let table = &slot[shared_proto::link::SLOT_HEADER..];
            let link = sim_hal::qemu::flash_cost(0, 0, table, sim_hal::qemu::DEFAULT_CHUNK);
            let _ = writeln!(
                report,
                "{robot}: {} (slot {} bytes at {SLOT_ADDRESS:#010x}, table {table_len} bytes; over the link {} frames, {} bytes, {:.1} ms at 115,200 baud)",
                image.join(robot).display(),
                slot.len(),
                link.frames,
                link.bytes,
                link.seconds_at(115_200) * 1000.0,
            );
        }
        Ok(())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&fresh);
        return Err(e);
    }
    // The old images step aside, the new ones take their place.
    let old = parent_dir.join(format!(".{name}.old-{}", std::process::id()));
    if image.exists() {
        std::fs::rename(image, &old).map_err(|e| io(image, e))?;
    }
    if let Err(e) = std::fs::rename(&fresh, image) {
        let _ = std::fs::rename(&old, image);
        let _ = std::fs::remove_dir_all(&fresh);
        return Err(io(image, e));
    }
    let _ = std::fs::remove_dir_all(&old);
    print!("{report}");
    let first = mission.robots.first().map_or("C1", |r| r.name.as_str());
    println!(
        "each run.sh boots its board with its table; to deploy the board as a car over the network, flashed by the station over its link:\n  rule-car --name {first} --mission {} --board qemu --firmware {}",
        mission_path.display(),
        image.join(first).join("rule-board.elf").display()
    );
    Ok(ExitCode::SUCCESS)
}
