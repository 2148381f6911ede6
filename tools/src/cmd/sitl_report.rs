//! What a SITL session reports beside `eval`'s metrics: each side's link
//! counters as JSON (`sitl vehicle --json`, `sitl run --json`'s `sitl`),
//! the one-line summaries `sitl vehicle` and `sitl firmware` print, and
//! `sitl run`'s link table.

use runtime::link::{FirmwareCounters, RxCounters};
use serde_json::{json, Value};

use firmware_sim::firmware_udp::FirmwareReport;
use firmware_sim::vehicle::{Clock, VehicleCounters};
use firmware_sim::{Processor, SitlConfig, SitlReport};

/// One side's counters as JSON: their fields, with the frames dropped
/// ([`RxCounters::dropped`], a sum rather than a field) added to `received`.
pub(crate) fn counters_json(counters: &impl serde::Serialize, rx: &RxCounters) -> Value {
    let mut value = json!(counters);
    value["received"]["dropped"] = json!(rx.dropped());
    value
}

/// The vehicle's counters as JSON.
pub(crate) fn vehicle_json(v: &VehicleCounters) -> Value {
    counters_json(v, &v.rx)
}

/// The firmware's counters as JSON.
pub(crate) fn firmware_json(f: &FirmwareCounters) -> Value {
    counters_json(f, &f.rx)
}

/// The `sitl` object `sitl run --json` adds to `eval`'s fields.
pub(crate) fn sitl_json(r: &SitlReport, cfg: &SitlConfig) -> Value {
    let (v, f) = (&r.vehicle, &r.firmware.counters);
    let clock = match cfg.clock {
        Clock::Lockstep { .. } => json!({ "mode": "lockstep" }),
        Clock::RealTime { speed } => {
            json!({ "mode": "realtime", "rate_hz": 1000.0 / f64::from(cfg.tick_ms), "speed": speed })
        }
    };
    let processor = match &cfg.processor {
        Processor::Host => json!("host"),
        Processor::Qemu(_) => json!({
            "board": "qemu-system-arm -machine mps2-an386 (Cortex-M4F)",
            "serial": r.firmware.serial,
            "pil": r.pil,
        }),
    };
    json!({
        "clock": clock,
        "firmware_on": processor,
        "tick_ms": cfg.tick_ms,
        "signed": cfg.firmware.signing.is_some(),
        "wall_s": r.wall_s,
        "ticks": v.ticks,
        "ticks_per_s": r.ticks_per_s(),
        "bytes_to_firmware_per_tick": bytes_per_tick(v),
        "frames_sent": v.frames_sent + f.frames_sent,
        "frames_received": v.rx.frames + f.rx.frames,
        "dropped": v.rx.dropped() + f.rx.dropped(),
        "crc_errors": v.rx.crc_errors + f.rx.crc_errors,
        "failsafe_events": v.failsafe_events,
        "firmware_holds": f.stale_events,
        "faults": cfg.faults,
        "vehicle": vehicle_json(v),
        "firmware": firmware_json(f),
        "proxy": r.proxy,
    })
}

/// Bytes the vehicle sent the firmware per tick flown: what a telemetry
/// radio between them must carry (0 before any tick).
pub(crate) fn bytes_per_tick(v: &VehicleCounters) -> f64 {
    v.bytes_to_firmware as f64 / v.ticks.max(1) as f64
}

pub(crate) fn vehicle_stats_line(v: &VehicleCounters) -> String {
    format!(
        "vehicle link: {} frames received, {} sent, {} dropped ({} CRC errors, {} garbage bytes, {}), {} failsafe events",
        v.rx.frames,
        v.frames_sent,
        v.rx.dropped(),
        v.rx.crc_errors,
        v.rx.garbage_bytes,
        signing_refusals(&v.rx),
        v.failsafe_events
    )
}

/// What signing refused, by cause.
pub(crate) fn signing_refusals(rx: &RxCounters) -> String {
    format!(
        "{} unsigned, {} bad signatures, {} replayed",
        rx.unsigned, rx.bad_signatures, rx.replayed
    )
}

pub(crate) fn firmware_stats_line(f: &FirmwareCounters) -> String {
    format!(
        "firmware link: {} frames received, {} sent, {} dropped ({} CRC errors, {} garbage bytes, {}), {} decisions, {} stale-telemetry holds",
        f.rx.frames,
        f.frames_sent,
        f.rx.dropped(),
        f.rx.crc_errors,
        f.rx.garbage_bytes,
        signing_refusals(&f.rx),
        f.decisions,
        f.stale_events
    )
}

pub(crate) fn link_table(r: &SitlReport) -> String {
    let FirmwareReport { counters: f, .. } = &r.firmware;
    let v = &r.vehicle;
    let mut out = String::from(match &r.pil {
        None => "link (over loopback UDP)\n",
        Some(_) => "link (firmware on QEMU's Cortex-M4F: its UART over TCP, bridged to UDP)\n",
    });
    out += &format!("  {:<22} {:>12} {:>12}\n", "", "vehicle", "firmware");
    let rows: [(&str, u64, u64); 6] = [
        ("frames received", v.rx.frames, f.rx.frames),
        ("frames sent", v.frames_sent, f.frames_sent),
        ("dropped", v.rx.dropped(), f.rx.dropped()),
        ("CRC errors", v.rx.crc_errors, f.rx.crc_errors),
        ("garbage bytes", v.rx.garbage_bytes, f.rx.garbage_bytes),
        ("failsafe / holds", v.failsafe_events, f.stale_events),
    ];
    for (name, a, b) in rows {
        out += &format!("  {name:<22} {a:>12} {b:>12}\n");
    }
    out += &format!(
        "  {:<22} {:>12} {:>12}\n",
        "offboard engaged", "-", f.offboard_engaged
    );
    if let Some(serial) = &r.firmware.serial {
        out += &format!(
            "  {:<22} {:>12} {:>12}\n",
            "UART frames / garbage",
            "-",
            format!("{} / {}", serial.frames, serial.garbage_bytes)
        );
    }
    if let Some(stack) = r.pil.and_then(|p| p.stack_peak_bytes) {
        out += &format!("  {:<22} {:>12} {:>12}\n", "peak stack, bytes", "-", stack);
    }
    if let Some(p) = &r.proxy {
        out += &format!(
            "  fault proxy            up: {} lost, {} corrupted, {} cut; down: {} lost, {} corrupted, {} cut\n",
            p.uplink.lost, p.uplink.corrupted, p.uplink.cut, p.downlink.lost, p.downlink.corrupted, p.downlink.cut
        );
    }
    out += &format!(
        "  {:<22} {:>12} ticks in {:.2} s ({:.0} ticks/s)\n",
        "flown",
        v.ticks,
        r.wall_s,
        r.ticks_per_s()
    );
    out += &format!(
        "  {:<22} {:>12.0} bytes a tick to the firmware\n",
        "link",
        bytes_per_tick(v)
    );
    out
}
