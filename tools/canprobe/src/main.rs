//! `canprobe`: exercise the chair's socketcan transport against a kernel CAN
//! interface, in the notation of can-utils (`123#DEADBEEF`), so its frames can
//! be checked with `candump` and `cansend`; and boot the chair's CANopen
//! devices (`canopen::master`) on it, then run SYNC cycles against them, so
//! the master meets another stack's devices (python-canopen's, in the vcan
//! guest).

use can::Transport;
use can::socket::SocketTransport;
use clap::{Parser, Subcommand};
use std::process::ExitCode;
use std::time::Duration;

mod boot;

#[derive(Parser)]
#[command(
    name = "canprobe",
    version,
    about = "Send and receive frames through the chair's socketcan transport"
)]
struct Cli {
    /// CAN interface, for example vcan0
    #[arg(long, default_value = "vcan0")]
    interface: String,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Send one frame, written as cansend does: ID#HEXDATA (11-bit id)
    Send { frame: String },
    /// Print N received frames as ID#HEXDATA, one per line
    Recv {
        #[arg(default_value_t = 1)]
        count: usize,
        /// Give up after this many seconds without a frame
        #[arg(long, default_value_t = 10.0)]
        timeout_s: f64,
        /// Begin each line with the frame's arrival (us since recv began)
        #[arg(long)]
        timestamps: bool,
    },
    /// Boot the devices of a bus description (reset, identity, heartbeat,
    /// PDO mapping, profile, start), print each one's outcome and boot time,
    /// then run SYNC cycles as io does: the devices watched (heartbeats,
    /// emergencies, each drive's controlword from its statusword, printed
    /// as `event: ...` when something changes), each drive commanded
    /// `--torque-per-mille` while every actuator can act, and the transmit
    /// PDOs of the last cycle printed as NAME 0xINDEXsubS=VALUE. Fails if
    /// any device did not boot or (without `--allow-missing`) any cycle
    /// missed a PDO.
    Boot {
        /// The bus description (its EDS files beside it)
        #[arg(long, default_value = "config/canopen/bus.toml")]
        bus: std::path::PathBuf,
        /// SYNC cycles after the boot
        #[arg(long, default_value_t = 10)]
        cycles: u32,
        /// Their period (ms); the transmit PDOs are awaited for 80 % of it
        #[arg(long, default_value_t = 10)]
        period_ms: u64,
        /// Target torque sent to each drive (per mille of its rated torque)
        #[arg(long, default_value_t = 0)]
        torque_per_mille: i16,
        /// A missing transmit PDO is no failure (a device's fault under test)
        #[arg(long)]
        allow_missing: bool,
    },
}

fn parse(frame: &str) -> Result<msgs::CanFrame, String> {
    let (id, data) = frame.split_once('#').ok_or("expected ID#HEXDATA")?;
    let id = u32::from_str_radix(id, 16).map_err(|e| format!("id: {e}"))?;
    if data.len() % 2 != 0 || data.len() > 16 {
        return Err("data must be 0 to 8 bytes in hex".into());
    }
    let bytes: Result<Vec<u8>, _> = (0..data.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&data[i..i + 2], 16))
        .collect();
    Ok(msgs::CanFrame::new(
        id,
        &bytes.map_err(|e| format!("data: {e}"))?,
    ))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = (|| -> Result<(), String> {
        let mut t = SocketTransport::open(&cli.interface).map_err(|e| e.to_string())?;
        match cli.command {
            Cmd::Send { frame } => t.send(&parse(&frame)?).map_err(|e| e.to_string()),
            Cmd::Boot {
                bus,
                cycles,
                period_ms,
                torque_per_mille,
                allow_missing,
            } => boot::run(
                &mut t,
                &bus,
                boot::Cycles {
                    count: cycles,
                    period: Duration::from_millis(period_ms.max(1)),
                    torque_per_mille,
                    allow_missing,
                },
            ),
            Cmd::Recv {
                count,
                timeout_s,
                timestamps,
            } => {
                let began = std::time::Instant::now();
                for _ in 0..count {
                    let f = t
                        .recv_timeout(Duration::from_secs_f64(timeout_s))
                        .map_err(|e| e.to_string())?
                        .ok_or("timed out")?;
                    let hex: String = f.payload().iter().map(|b| format!("{b:02X}")).collect();
                    if timestamps {
                        print!("{} ", began.elapsed().as_micros());
                    }
                    println!("{:03X}#{hex}", f.id);
                }
                Ok(())
            }
        }
    })();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("canprobe: {e}");
            ExitCode::FAILURE
        }
    }
}
