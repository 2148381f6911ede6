//! Processor in the loop: the tracking firmware built for a Cortex-M4F
//! (`runtime/mcu`, image `tfdqn-mcu-firmware`) flying the simulated vehicle
//! from QEMU's MPS2-AN386 board.
//!
//! [`fly`] writes the policy partition (the blob and the firmware's
//! settings, [`Partition`]) to a file that QEMU's loader places at
//! [`MPS2_PARTITION_ADDR`], starts `qemu-system-arm` with the board's UART0
//! on a TCP socket, and bridges that socket to the vehicle's UDP port the
//! way a telemetry radio and a MAVLink router would: bytes from the UART are
//! cut into frames ([`SerialFramer`], the same framer the firmware runs) and
//! each frame goes out as one datagram; datagrams from the vehicle are
//! written to the UART as they are.
//!
//! Why TCP and not QEMU's `udp` character device: that device sends every
//! byte the guest writes to the UART as a datagram of its own, so a 40-byte
//! setpoint would reach the vehicle as 40 one-byte datagrams. A serial line
//! is a byte stream; TCP carries one without loss or reordering.
//!
//! When the vehicle powers off, the firmware prints its [`FirmwareReport`]
//! over semihosting and exits; the report is decoded here, so `sitl run`
//! prints the same statistics whichever processor flew.

use std::io::{self, BufRead as _, Read as _, Write as _};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use runtime::link::{
    FirmwareReport, Partition, RxCounters, SerialFramer, MPS2_PARTITION_ADDR, MPS2_PARTITION_LEN,
};

/// How long QEMU may take to boot and connect its UART.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(20);
/// How long the firmware may take to report once the vehicle is done, at
/// least: only a firmware that never ends should meet it. 5 s was met by a
/// healthy flight in `.ci/run`, with eight PIL tests' QEMUs sharing two
/// cores (`pil.rs`, `garbage_on_the_uart_is_counted_and_dropped`, which
/// takes 3 s alone).
const REPORT_GRACE: Duration = Duration::from_secs(30);
/// How often the bridge and the supervisor look at their stop flags.
const POLL: Duration = Duration::from_millis(5);

/// Which QEMU, and which firmware image.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Qemu {
    /// The `qemu-system-arm` to run (a name on `PATH`, or a path).
    pub binary: PathBuf,
    /// The firmware's ELF image.
    pub image: PathBuf,
}

impl Qemu {
    /// Where `bash runtime/mcu/check.sh` (or `cargo build --release` in
    /// `runtime/mcu`) puts the firmware image: `$CARGO_TARGET_DIR`, else the
    /// workspace's `target`, then `mcu/thumbv7em-none-eabihf/release`.
    pub fn default_image() -> PathBuf {
        std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../target")))
            .join("mcu/thumbv7em-none-eabihf/release/tfdqn-mcu-firmware")
    }
}

impl Default for Qemu {
    fn default() -> Qemu {
        Qemu {
            binary: PathBuf::from("qemu-system-arm"),
            image: Qemu::default_image(),
        }
    }
}

/// What a processor-in-the-loop run measured besides the firmware's own
/// report: the serial-to-UDP bridge's view and the target's stack.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct PilCounters {
    /// The bridge's framer over the bytes the firmware sent: any drop here
    /// is a firmware bug, since nothing corrupts the TCP leg.
    pub from_firmware: RxCounters,
    /// Bytes written to the firmware's UART.
    pub bytes_to_firmware: u64,
    /// The firmware's peak stack over the whole flight, measured on the
    /// target by painting (`pil: stack` on semihosting).
    pub stack_peak_bytes: Option<u64>,
}

/// What [`fly`] hands back.
#[derive(Clone, Copy, Debug)]
pub struct QemuReport {
    /// The firmware's own report, from the emulated processor.
    pub firmware: FirmwareReport,
    /// The rest of what the run measured.
    pub pil: PilCounters,
}

/// Flies the policy `partition` holds from QEMU against the vehicle at
/// `vehicle` until the vehicle powers off, `stop` is set, or `wall_limit`
/// passes.
pub fn fly(
    qemu: &Qemu,
    partition: &Partition<'_>,
    vehicle: SocketAddr,
    stop: &AtomicBool,
    wall_limit: Duration,
) -> anyhow::Result<QemuReport> {
    anyhow::ensure!(
        qemu.image.is_file(),
        "the Cortex-M4F firmware image {} is not there: build it with `bash runtime/mcu/check.sh` \
         (or `cargo build --release` in runtime/mcu; both need rustup's thumbv7em-none-eabihf target)",
        qemu.image.display()
    );
    let partition = partition.to_vec();
    anyhow::ensure!(
        partition.len() <= MPS2_PARTITION_LEN,
        "the policy partition is {} bytes; the board's holds {MPS2_PARTITION_LEN}",
        partition.len()
    );
    let mut partition_file = tempfile::Builder::new()
        .prefix("tfdqn-partition-")
        .suffix(".bin")
        .tempfile()
        .context("creating the policy partition's file")?;
    partition_file.write_all(&partition)?;
    partition_file.flush()?;

    let listener = TcpListener::bind("127.0.0.1:0").context("binding the UART's TCP socket")?;
    let port = listener.local_addr()?.port();
    let mut qemu_process = KillOnDrop(
        Command::new(&qemu.binary)
            .args(["-machine", "mps2-an386", "-cpu", "cortex-m4"])
            .args(["-display", "none", "-monitor", "none"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .arg("-chardev")
            .arg(format!(
                "socket,id=uart0,host=127.0.0.1,port={port},nodelay=on"
            ))
            .args(["-serial", "chardev:uart0"])
            .arg("-kernel")
            .arg(&qemu.image)
            .arg("-device")
            .arg(format!(
                "loader,file={},addr={MPS2_PARTITION_ADDR:#x},force-raw=on",
                partition_file.path().display()
            ))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| {
                format!(
                    "cannot start {} (apt-get install qemu-system-arm)",
                    qemu.binary.display()
                )
            })?,
    );
    let child = &mut qemu_process.0;
    let stdout = collect(child.stdout.take().expect("piped"));
    let stderr = collect(child.stderr.take().expect("piped"));

    let uart = match accept(&listener, child) {
        Ok(uart) => uart,
        Err(e) => {
            let _ = child.kill();
            let _ = child.wait();
            let said = finish_output(stderr);
            anyhow::bail!("{e:#}; qemu said: {}", said.trim());
        }
    };
    uart.set_nodelay(true)?;
    let udp = UdpSocket::bind("127.0.0.1:0").context("binding the bridge's UDP socket")?;
    udp.connect(vehicle)?;
    udp.set_read_timeout(Some(POLL))?;

    let start = Instant::now();
    let done = Arc::new(AtomicBool::new(false));
    let (status, mut pil) = std::thread::scope(|s| -> anyhow::Result<_> {
        let up = {
            let (mut uart, udp) = (uart.try_clone()?, udp.try_clone()?);
            s.spawn(move || {
                let mut framer = SerialFramer::new();
                let mut buf = [0u8; 4096];
                while let Ok(n @ 1..) = uart.read(&mut buf) {
                    framer.feed(&buf[..n], |frame| {
                        // A vehicle not up yet refuses (ICMP); the firmware's
                        // next heartbeat tries again.
                        let _ = udp.send(frame);
                    });
                }
                *framer.counters()
            })
        };
        let down = {
            let (mut uart, udp, done) = (uart.try_clone()?, udp.try_clone()?, done.clone());
            s.spawn(move || -> u64 {
                let mut buf = vec![0u8; 65_536];
                let mut sent = 0u64;
                while !done.load(Ordering::Relaxed) {
                    match udp.recv(&mut buf) {
                        Ok(n) => {
                            if uart.write_all(&buf[..n]).is_err() {
                                break;
                            }
                            sent += n as u64;
                        }
                        Err(e) if transient(&e) => {}
                        Err(_) => break,
                    }
                }
                sent
            })
        };
        let mut stopped_at: Option<Instant> = None;
        let status = loop {
            if let Some(status) = child.try_wait()? {
                break Some(status);
            }
            if stopped_at.is_none()
                && (stop.load(Ordering::Relaxed) || start.elapsed() > wall_limit)
            {
                stopped_at = Some(Instant::now());
            }
            if stopped_at.is_some_and(|t| t.elapsed() > report_grace(t - start)) {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(POLL);
        };
        done.store(true, Ordering::Relaxed);
        let _ = uart.shutdown(Shutdown::Both);
        let from_firmware = up.join().unwrap_or_default();
        let bytes_to_firmware = down.join().unwrap_or_default();
        Ok((
            status,
            PilCounters {
                from_firmware,
                bytes_to_firmware,
                stack_peak_bytes: None,
            },
        ))
    })?;
    let out = finish_output(stdout);
    let err = finish_output(stderr);
    let (firmware, stack) = parse_output(&out).with_context(|| match status {
        Some(s) => format!("the firmware on QEMU ({s}); qemu said: {}", err.trim()),
        None => format!(
            "the firmware on QEMU did not finish within the longer of {:.0} s and twice the flight's own \
             time after the vehicle, and was stopped",
            REPORT_GRACE.as_secs_f64()
        ),
    })?;
    if let runtime::link::Phase::Failed(why) = firmware.phase {
        anyhow::bail!(
            "the firmware on QEMU gave up setting up the vehicle: {why} ({})",
            crate::firmware_udp::setup_history(&firmware.counters)
        );
    }
    pil.stack_peak_bytes = stack;
    Ok(QemuReport { firmware, pil })
}

fn transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock
            | io::ErrorKind::TimedOut
            | io::ErrorKind::Interrupted
            | io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionReset
    )
}

/// Kills QEMU if [`fly`] returns early (an error, a panic); a no-op once
/// it has exited.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits for QEMU's UART to connect, or for QEMU to give up.
fn accept(listener: &TcpListener, child: &mut Child) -> anyhow::Result<TcpStream> {
    listener.set_nonblocking(true)?;
    let start = Instant::now();
    loop {
        match listener.accept() {
            Ok((stream, _)) => {
                stream.set_nonblocking(false)?;
                return Ok(stream);
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(e).context("accepting QEMU's UART connection"),
        }
        if let Some(status) = child.try_wait()? {
            anyhow::bail!("QEMU exited ({status}) before its UART connected");
        }
        anyhow::ensure!(
            start.elapsed() < CONNECT_TIMEOUT,
            "QEMU's UART did not connect within {} s",
            CONNECT_TIMEOUT.as_secs()
        );
        std::thread::sleep(POLL);
    }
}

/// How long the firmware may take to finish once the vehicle has: at least
/// [`REPORT_GRACE`], or twice as long as the flight itself took, so that a
/// machine slowed by other work (which slows QEMU's flight and its ending
/// alike) gets more time instead of a spurious failure.
fn report_grace(flight: Duration) -> Duration {
    REPORT_GRACE.max(2 * flight)
}

/// Reads a pipe to its end on a thread of its own (so QEMU never blocks
/// writing to it).
fn collect(mut pipe: impl io::Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = pipe.read_to_end(&mut bytes);
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

fn finish_output(h: std::thread::JoinHandle<String>) -> String {
    h.join().unwrap_or_default()
}

/// The firmware's semihosting lines: an error, a refused vehicle, or the
/// report and the peak stack.
pub fn parse_output(out: &str) -> anyhow::Result<(FirmwareReport, Option<u64>)> {
    let (mut report, mut stack) = (None, None);
    for line in io::Cursor::new(out).lines() {
        let line = line?;
        if let Some(e) = line.strip_prefix("pil: error: ") {
            anyhow::bail!("the firmware refused to fly: {e}");
        }
        if let Some(m) = line.strip_prefix("pil: wrong vehicle: ") {
            anyhow::bail!(
                "the vehicle is not the one the policy was trained for ({m}); the firmware did not arm it \
                 (--force flies it anyway)"
            );
        }
        if let Some(bytes) = line.strip_prefix("pil: stack ") {
            stack = bytes.trim().parse().ok();
        }
        if let Some(hex) = line.strip_prefix("pil-report ") {
            let bytes = decode_hex(hex.trim()).context("the firmware's report is not hex")?;
            report = Some(
                postcard::from_bytes::<FirmwareReport>(&bytes)
                    .context("the firmware's report does not decode")?,
            );
        }
    }
    let report = report.ok_or_else(|| anyhow::anyhow!("ended without a report"))?;
    Ok((report, stack))
}

fn decode_hex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok())
        .collect()
}
