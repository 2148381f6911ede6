//! The parameter client: reads the vehicle's `TRK_*` parameters ([`Param`],
//! the world's motion and camera rules) once, at set-up.
//!
//! A reading asks for the whole list first (PARAM_REQUEST_LIST, #21); once
//! some values have come, it asks for the first one still missing by name
//! (PARAM_REQUEST_READ, #20). It asks again every `retry_ms`. When every
//! parameter is in, it reports [`ParamEvent::Read`]; an autopilot without
//! them gets, after `params_timeout_ms`, the vehicle the blob was trained
//! for (the first of its envelope's) and the documented defaults, and
//! [`ParamEvent::Defaulted`]. What the firmware does next (check the
//! vehicle, refuse it or fly it) is the firmware's.
//!
//! The values are read once: one that comes outside a reading (a value
//! changing under a flight) or that [`Param::accepts`] refuses (NaN, a move
//! of 1e30 m) is counted in `rejected_params` and never flown.

use mavlink::dialects::common::{PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA};

use crate::action::ActionSet;
use crate::blob::Blob;
use crate::link::firmware::{FirmwareConfig, FirmwareCounters, Outbox, Port};
use crate::link::wire::{self, Param};
use crate::perception::VehicleSpec;

/// What a reading tells the firmware when it ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ParamEvent {
    /// Every parameter arrived from the autopilot.
    Read,
    /// `params_timeout_ms` passed: what the autopilot did not send was
    /// filled from the blob's envelope and the defaults.
    Defaulted,
}

/// A reading in progress.
#[derive(Clone, Copy, Debug)]
struct Reading {
    /// When it started: `params_timeout_ms` counts from here.
    since_ms: u64,
    /// When the last request went out: `retry_ms` counts from here.
    sent_ms: u64,
}

/// The `TRK_*` values read so far, and the reading, while there is one.
#[derive(Clone, Debug)]
pub(crate) struct ParamClient {
    values: [Option<f32>; Param::COUNT],
    reading: Option<Reading>,
}

impl ParamClient {
    /// A client that holds no value and is not reading (no vehicle yet).
    pub(crate) fn new() -> ParamClient {
        ParamClient {
            values: [None; Param::COUNT],
            reading: None,
        }
    }

    /// A reading from nothing, started at `now_ms` with its first request.
    pub(crate) fn start(now_ms: u64, port: &mut Port, out: &mut Outbox) -> ParamClient {
        let mut client = ParamClient {
            values: [None; Param::COUNT],
            reading: Some(Reading {
                since_ms: now_ms,
                sent_ms: now_ms,
            }),
        };
        client.request(now_ms, port, out);
        client
    }

    /// Stops the reading (the firmware gave up, or the vehicle powered
    /// off); the values read stay, as the vehicle the firmware knew.
    pub(crate) fn cancel(&mut self) {
        self.reading = None;
    }

    /// The values read so far, by [`Param::index`].
    #[cfg(all(test, feature = "std"))]
    pub(crate) fn values(&self) -> &[Option<f32>; Param::COUNT] {
        &self.values
    }

    /// The value of `p`, NaN until there is one (which every check refuses).
    pub(crate) fn value(&self, p: Param) -> f32 {
        self.values[p.index()].unwrap_or(f32::NAN)
    }

    /// The vehicle these values describe.
    pub(crate) fn vehicle_spec(&self) -> VehicleSpec {
        let n_levels = self.value(Param::NLevels);
        VehicleSpec {
            step_m: self.value(Param::StepM),
            h_min_m: self.value(Param::HMinM),
            h_max_m: self.value(Param::HMaxM),
            // Saturating: NaN becomes 0, which the runtime treats as one level.
            n_levels: n_levels.clamp(0.0, f32::from(u16::MAX)) as u16,
            fov_half_angle_rad: self.value(Param::FovRad),
            margin_m: self.value(Param::MarginM),
            hold_enabled: self.value(Param::Hold) > 0.5,
        }
    }

    /// The decision period, ms of vehicle time: `TRK_TICK_MS`, or
    /// `default_tick_ms` (at least 1) without a usable one.
    pub(crate) fn tick_ms(&self, default_tick_ms: u32) -> u32 {
        let t = self.value(Param::TickMs);
        if Param::TickMs.accepts(t) {
            t as u32
        } else {
            default_tick_ms.max(1)
        }
    }

    /// Whether the vehicle stamps every tick with its camera report and
    /// fence id (`TRK_TICK_RPT`).
    pub(crate) fn tick_reports(&self) -> bool {
        self.value(Param::TickReports) == 1.0
    }

    /// A PARAM_VALUE for `param`: kept if a reading wants it and the value
    /// can be that parameter's, else counted and dropped.
    pub(crate) fn on_value(
        &mut self,
        param: Param,
        value: f32,
        counters: &mut FirmwareCounters,
    ) -> Option<ParamEvent> {
        if self.reading.is_none() || !param.accepts(value) {
            // Read once, at set-up: a value changing under a flight (or a
            // broken one) is not flown.
            counters.rejected_params += 1;
            return None;
        }
        self.values[param.index()] = Some(value);
        if self.values.iter().all(Option::is_some) {
            self.reading = None;
            return Some(ParamEvent::Read);
        }
        None
    }

    /// Lets time pass: after `params_timeout_ms` the missing values are
    /// defaulted (from `blob`'s envelope) and the reading ends; before, an
    /// unanswered request is sent again every `retry_ms`.
    pub(crate) fn poll(
        &mut self,
        now_ms: u64,
        cfg: &FirmwareConfig,
        blob: &Blob<'_>,
        port: &mut Port,
        out: &mut Outbox,
    ) -> Option<ParamEvent> {
        let reading = self.reading?;
        if now_ms.saturating_sub(reading.since_ms) >= cfg.params_timeout_ms {
            self.default_missing(blob, cfg.default_tick_ms, &mut port.counters);
            self.reading = None;
            return Some(ParamEvent::Defaulted);
        }
        if now_ms.saturating_sub(reading.sent_ms) >= cfg.retry_ms {
            port.counters.retries += 1;
            self.request(now_ms, port, out);
        }
        None
    }

    /// Fills the parameters the autopilot did not send: the blob's envelope
    /// for the motion and camera, no margin, `hold` as the blob's action
    /// set has it, `default_tick_ms`, no tick reports.
    fn default_missing(
        &mut self,
        blob: &Blob<'_>,
        default_tick_ms: u32,
        counters: &mut FirmwareCounters,
    ) {
        let e = blob.metadata().envelope.first_vehicle();
        let hold = blob.action_set() == ActionSet::WithHold;
        for p in Param::ALL {
            let value = match p {
                Param::StepM => e.step_m,
                Param::HMinM => e.h_min_m,
                Param::HMaxM => e.h_max_m,
                Param::NLevels => f32::from(e.n_levels),
                Param::FovRad => e.fov_half_angle_deg * (core::f32::consts::PI / 180.0),
                Param::MarginM => 0.0,
                Param::Hold => f32::from(u8::from(hold)),
                Param::TickMs => default_tick_ms as f32,
                Param::TickReports => 0.0,
            };
            let slot = &mut self.values[p.index()];
            if slot.is_none() {
                *slot = Some(value);
                counters.params_defaulted += 1;
            }
        }
    }

    /// Asks for what is missing: the whole list while nothing has come,
    /// else the first missing one by name.
    fn request(&mut self, now_ms: u64, port: &mut Port, out: &mut Outbox) {
        if let Some(reading) = self.reading.as_mut() {
            reading.sent_ms = now_ms;
        }
        match Param::ALL.iter().find(|p| self.values[p.index()].is_none()) {
            Some(p) if self.values.iter().any(Option::is_some) => {
                let read = PARAM_REQUEST_READ_DATA {
                    param_index: -1,
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                    param_id: p.name().into(),
                };
                port.send(&read, out);
            }
            _ => {
                let list = PARAM_REQUEST_LIST_DATA {
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                };
                port.send(&list, out);
            }
        }
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use mavlink::dialects::common::{MavAutopilot, MavMessage};

    use super::{ParamClient, ParamEvent};
    use crate::link::firmware::harness::{bytes, port, Harness};
    use crate::link::firmware::{FirmwareConfig, Outbox, Phase};
    use crate::link::wire::Param;
    use crate::Blob;

    /// The client on its own: the list first, then the first missing
    /// parameter by name; with all of them in, it stops reading and
    /// refuses any more.
    #[test]
    fn a_reading_asks_for_the_list_then_for_what_is_missing_by_name() {
        let cfg = FirmwareConfig::default();
        let blob = Blob::load(bytes()).unwrap();
        let (mut port, mut out) = (port(), Outbox::new());
        let mut params = ParamClient::start(0, &mut port, &mut out);
        let asked = Harness::answers(&out);
        assert!(
            matches!(asked[..], [MavMessage::PARAM_REQUEST_LIST(_)]),
            "{asked:?}"
        );
        assert_eq!(params.on_value(Param::StepM, 2.0, &mut port.counters), None);
        out.clear();
        assert_eq!(
            params.poll(cfg.retry_ms, &cfg, &blob, &mut port, &mut out),
            None
        );
        let asked = Harness::answers(&out);
        let by_name = |m: &MavMessage| match m {
            MavMessage::PARAM_REQUEST_READ(r) => r.param_id.to_str() == Ok("TRK_HMIN_M"),
            _ => false,
        };
        assert!(asked.len() == 1 && by_name(&asked[0]), "{asked:?}");
        let rest = [5.0, 40.0, 8.0, 0.5, 0.0, 0.0, 100.0, 0.0];
        let mut last = None;
        for (p, v) in Param::ALL.into_iter().skip(1).zip(rest) {
            last = params.on_value(p, v, &mut port.counters);
        }
        assert_eq!(last, Some(ParamEvent::Read));
        assert_eq!(params.on_value(Param::StepM, 3.0, &mut port.counters), None);
        assert_eq!(port.counters.rejected_params, 1);
        assert_eq!(params.value(Param::StepM), 2.0, "read once");
        out.clear();
        assert_eq!(
            params.poll(cfg.params_timeout_ms, &cfg, &blob, &mut port, &mut out),
            None
        );
        assert!(out.is_empty(), "no reading, no request");
        assert_eq!(port.counters.params_defaulted, 0);
    }

    #[test]
    fn an_autopilot_without_trk_parameters_is_flown_as_the_blobs_envelope() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        assert_eq!(b.fw.phase(), Phase::Params);
        b.poll(cfg.params_timeout_ms - 1);
        assert_eq!(b.fw.phase(), Phase::Params, "still asking");
        b.poll(1);
        assert_eq!(b.fw.phase(), Phase::Fence);
        assert_eq!(b.fw.counters().params_defaulted, Param::COUNT as u64);
        let spec = b.fw.vehicle_spec();
        let e = crate::format::TrainedVehicle::PAPER;
        assert_eq!(
            (spec.step_m, spec.h_min_m, spec.h_max_m),
            (e.step_m, e.h_min_m, e.h_max_m)
        );
        assert_eq!(b.tick_ms(), cfg.default_tick_ms);
    }

    #[test]
    fn broken_parameters_are_refused_and_counted() {
        let mut b = Harness::new(FirmwareConfig::default());
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        for (name, v) in [
            ("TRK_STEP_M", f32::NAN),
            ("TRK_STEP_M", 1e30),
            ("TRK_NLEVELS", 2.5),
        ] {
            b.send(&mavlink::dialects::common::PARAM_VALUE_DATA {
                param_value: v,
                param_id: name.into(),
                ..Default::default()
            });
        }
        assert_eq!(b.fw.counters().rejected_params, 3);
        assert!(b.param_values().iter().all(Option::is_none));
    }
}
