//! The parameter server (MAVLink's parameter protocol: PARAM_REQUEST_LIST,
//! PARAM_REQUEST_READ, PARAM_SET, answered with PARAM_VALUE and, for a
//! refusal, PARAM_ERROR and a STATUSTEXT).
//!
//! It serves the world's `TRK_*` rules (the scenario's, read-only: the
//! firmware checks them against what its policy was trained for), then the
//! four PX4 parameters the vehicle implements, COM_OF_LOSS_T,
//! COM_DISARM_LAND, COM_OBL_RC_ACT (an INT32, encoded byte for byte as
//! PX4 does) and MIS_TAKEOFF_ALT, which are writable. The server has no state of its
//! own: the values are the vehicle's configuration ([`VehicleConfig`]),
//! read from it and written into it, and like a PX4's parameters they
//! outlive every episode.
//!
//! [`VehicleConfig`]: super::VehicleConfig

use runtime::link::mavlink::dialects::common::{
    MavParamError, MavParamType, MavSeverity, PARAM_ERROR_DATA, PARAM_REQUEST_READ_DATA,
    PARAM_SET_DATA, PARAM_VALUE_DATA, STATUSTEXT_DATA,
};
use runtime::link::wire::Param;
use runtime::link::RawFrame;

use super::{Datagram, LossAction, Vehicle};

/// Fewest ticks COM_OF_LOSS_T may be set to (see `min_offboard_loss_s`).
pub(super) const MIN_OFFBOARD_LOSS_TICKS: u32 = 3;

/// The parameters the vehicle serves: the world's `TRK_*` rules
/// (read-only), then PX4's that it implements (writable).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum VehicleParam {
    Trk(Param),
    /// COM_OF_LOSS_T, seconds.
    OffboardLossS,
    /// COM_DISARM_LAND, seconds (negative: never).
    DisarmLandS,
    /// COM_OBL_RC_ACT, the offboard-loss action: an INT32.
    OffboardLossAction,
    /// MIS_TAKEOFF_ALT, metres above home.
    TakeoffAltM,
}

impl VehicleParam {
    const COUNT: usize = Param::COUNT + 4;

    fn at(index: usize) -> Option<VehicleParam> {
        match index.checked_sub(Param::COUNT) {
            None => Param::ALL.get(index).copied().map(VehicleParam::Trk),
            Some(0) => Some(VehicleParam::OffboardLossS),
            Some(1) => Some(VehicleParam::DisarmLandS),
            Some(2) => Some(VehicleParam::OffboardLossAction),
            Some(3) => Some(VehicleParam::TakeoffAltM),
            Some(_) => None,
        }
    }

    fn index(self) -> usize {
        match self {
            VehicleParam::Trk(p) => p.index(),
            VehicleParam::OffboardLossS => Param::COUNT,
            VehicleParam::DisarmLandS => Param::COUNT + 1,
            VehicleParam::OffboardLossAction => Param::COUNT + 2,
            VehicleParam::TakeoffAltM => Param::COUNT + 3,
        }
    }

    fn name(self) -> &'static str {
        match self {
            VehicleParam::Trk(p) => p.name(),
            VehicleParam::OffboardLossS => "COM_OF_LOSS_T",
            VehicleParam::DisarmLandS => "COM_DISARM_LAND",
            VehicleParam::OffboardLossAction => "COM_OBL_RC_ACT",
            VehicleParam::TakeoffAltM => "MIS_TAKEOFF_ALT",
        }
    }

    /// Its type, as PX4 declares it.
    fn kind(self) -> MavParamType {
        match self {
            VehicleParam::OffboardLossAction => MavParamType::MAV_PARAM_TYPE_INT32,
            _ => MavParamType::MAV_PARAM_TYPE_REAL32,
        }
    }

    fn named(id: &[u8]) -> Option<VehicleParam> {
        (0..VehicleParam::COUNT)
            .filter_map(VehicleParam::at)
            .find(|p| p.name().as_bytes() == id)
    }
}

impl Vehicle {
    /// The value in force of `param` as PARAM_VALUE carries it: a REAL32
    /// as it is, an INT32 byte for byte in the float's place (PX4's
    /// encoding, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, which
    /// MAVSDK and QGroundControl decode for a PX4).
    fn param_wire_value(&self, param: VehicleParam) -> f32 {
        match param {
            VehicleParam::OffboardLossAction => {
                f32::from_bits(self.cfg.offboard_loss_action.value() as u32)
            }
            _ => self.param_value(param),
        }
    }

    /// The value in force of `param` (an INT32's as a number).
    fn param_value(&self, param: VehicleParam) -> f32 {
        let s = &self.cfg.scenario;
        match param {
            VehicleParam::Trk(p) => match p {
                Param::StepM => s.uav.step_m as f32,
                Param::HMinM => s.uav.h_min_m as f32,
                Param::HMaxM => s.uav.h_max_m as f32,
                Param::NLevels => s.uav.n_levels as f32,
                Param::FovRad => s.fov.half_angle_rad() as f32,
                Param::MarginM => s.uav.margin_m as f32,
                Param::Hold => f32::from(u8::from(s.uav.hold_enabled)),
                Param::TickMs => self.cfg.tick_ms as f32,
                // Every tick carries its camera report and fence stamp.
                Param::TickReports => 1.0,
            },
            VehicleParam::OffboardLossS => self.cfg.offboard_loss_ms as f32 / 1000.0,
            VehicleParam::DisarmLandS => self
                .cfg
                .disarm_after_land_ms
                .map_or(-1.0, |ms| ms as f32 / 1000.0),
            VehicleParam::OffboardLossAction => self.cfg.offboard_loss_action.value() as f32,
            VehicleParam::TakeoffAltM => self.cfg.takeoff_alt_m.unwrap_or(
                self.cfg
                    .scenario
                    .uav
                    .altitude_m(self.cfg.scenario.start_level) as f32,
            ),
        }
    }

    /// PARAM_VALUE for `param`, within the asker's reply budget.
    fn reply_param(&mut self, peer: usize, param: VehicleParam, reply: &mut Datagram) {
        let pv = PARAM_VALUE_DATA {
            param_value: self.param_wire_value(param),
            param_count: VehicleParam::COUNT as u16,
            param_index: param.index() as u16,
            param_id: param.name().into(),
            param_type: param.kind(),
        };
        self.reply_to(peer, &pv, reply);
    }

    /// PARAM_REQUEST_LIST: every parameter, in index order, within the
    /// asker's reply budget.
    pub(super) fn on_param_request_list(&mut self, peer: usize, reply: &mut Datagram) {
        for index in 0..VehicleParam::COUNT {
            if let Some(param) = VehicleParam::at(index) {
                self.reply_param(peer, param, reply);
            }
        }
    }

    /// PARAM_REQUEST_READ: one parameter, by index or else by name; a
    /// request for none of them is counted as ignored.
    pub(super) fn on_param_request_read(
        &mut self,
        peer: usize,
        read: &PARAM_REQUEST_READ_DATA,
        reply: &mut Datagram,
    ) {
        let by_index = usize::try_from(read.param_index)
            .ok()
            .and_then(VehicleParam::at);
        let by_name = || VehicleParam::named(read.param_id.to_str().unwrap_or("").as_bytes());
        match by_index.or_else(by_name) {
            Some(param) => self.reply_param(peer, param, reply),
            None => self.counters.rx.ignored += 1,
        }
    }

    /// The shortest offboard-loss timeout accepted: [`MIN_OFFBOARD_LOSS_TICKS`]
    /// ticks. PX4 accepts 0, which fails offboard every tick; a controller
    /// answering each tick needs at least a few to be late in.
    fn min_offboard_loss_s(&self) -> f32 {
        (MIN_OFFBOARD_LOSS_TICKS * self.cfg.tick_ms.max(1)) as f32 / 1000.0
    }

    /// PARAM_SET: PX4's COM_OF_LOSS_T (from [`MIN_OFFBOARD_LOSS_TICKS`]
    /// ticks to 60 s) and COM_DISARM_LAND (−1–20 s)
    /// are written and answered with PARAM_VALUE; the `TRK_*` rules are the
    /// scenario's and read-only: refused with PARAM_ERROR, a STATUSTEXT and
    /// PARAM_VALUE with the value in force (what a client without
    /// PARAM_ERROR sees as "not changed").
    pub(super) fn on_param_set(
        &mut self,
        peer: usize,
        set: &PARAM_SET_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let id = set.param_id.to_str().unwrap_or("");
        let value = set.param_value;
        let Some(param) = VehicleParam::named(id.as_bytes()) else {
            self.counters.params_refused += 1;
            self.param_error(
                peer,
                id,
                -1,
                MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
                frame,
                reply,
            );
            return;
        };
        let error = match param {
            VehicleParam::Trk(_) => Some(MavParamError::MAV_PARAM_ERROR_READ_ONLY),
            VehicleParam::OffboardLossS
                if value.is_finite() && (self.min_offboard_loss_s()..=60.0).contains(&value) =>
            {
                self.cfg.offboard_loss_ms = (value * 1000.0).round() as u32;
                None
            }
            VehicleParam::DisarmLandS if value.is_finite() && (-1.0..=20.0).contains(&value) => {
                self.cfg.disarm_after_land_ms =
                    (value >= 0.0).then(|| (value * 1000.0).round() as u32);
                None
            }
            VehicleParam::TakeoffAltM
                if value.is_finite()
                    && (self.cfg.scenario.uav.h_min_m..=self.cfg.scenario.uav.h_max_m)
                        .contains(&f64::from(value)) =>
            {
                self.cfg.takeoff_alt_m = Some(value);
                None
            }
            VehicleParam::OffboardLossAction => {
                // Byte for byte when sent as an INT32 (PX4's encoding); a
                // client that sends the number as a REAL32 is read too.
                let v = match set.param_type {
                    MavParamType::MAV_PARAM_TYPE_INT32 => Some(value.to_bits() as i32),
                    _ if value.fract() == 0.0 && value.abs() < 1e6 => Some(value as i32),
                    _ => None,
                };
                match v.and_then(LossAction::of_value) {
                    Some(action) => {
                        self.cfg.offboard_loss_action = action;
                        None
                    }
                    None => Some(MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE),
                }
            }
            _ => Some(MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE),
        };
        match error {
            None => self.counters.params_set += 1,
            Some(e) => {
                self.counters.params_refused += 1;
                self.param_error(peer, id, param.index() as i16, e, frame, reply);
                let why = if e == MavParamError::MAV_PARAM_ERROR_READ_ONLY {
                    format!("{} is read-only (the scenario's rule)", param.name())
                } else if param == VehicleParam::OffboardLossAction {
                    format!("{}: 3 (RTL), 4 (Land) or 5 (Hold)", param.name())
                } else if param == VehicleParam::TakeoffAltM {
                    let band = &self.cfg.scenario.uav;
                    format!("{}: {} to {} m", param.name(), band.h_min_m, band.h_max_m)
                } else {
                    format!("{} = {value} is out of range", param.name())
                };
                let st = STATUSTEXT_DATA {
                    severity: MavSeverity::MAV_SEVERITY_WARNING,
                    text: why.as_str().into(),
                    id: 0,
                    chunk_seq: 0,
                };
                self.reply_to(peer, &st, reply);
            }
        }
        self.reply_param(peer, param, reply);
    }

    /// PARAM_ERROR for the parameter named `id`: why it was not set.
    fn param_error(
        &mut self,
        peer: usize,
        id: &str,
        index: i16,
        error: MavParamError,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let pe = PARAM_ERROR_DATA {
            param_index: index,
            target_system: frame.system_id,
            target_component: frame.component_id,
            param_id: id.into(),
            error,
        };
        self.reply_to(peer, &pe, reply);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::MavMessage;

    #[test]
    fn parameters_are_written_or_refused_clearly() {
        let mut b = Harness::new(false);
        let set = |id: &str, value: f32| PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        };
        let r = b.send(GCS, &set("COM_OF_LOSS_T", 2.5));
        assert!(matches!(&r[..], [MavMessage::PARAM_VALUE(v)] if v.param_value == 2.5));
        assert_eq!(b.v.cfg.offboard_loss_ms, 2500);
        let r = b.send(GCS, &set("TRK_STEP_M", 3.0));
        assert!(
            matches!(&r[..], [MavMessage::PARAM_ERROR(e), MavMessage::STATUSTEXT(_), MavMessage::PARAM_VALUE(v)]
                if e.error == MavParamError::MAV_PARAM_ERROR_READ_ONLY && v.param_value == 2.0),
            "{r:?}"
        );
        let r = b.send(GCS, &set("COM_OF_LOSS_T", f32::NAN));
        assert!(
            matches!(&r[0], MavMessage::PARAM_ERROR(e) if e.error == MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
        );
        assert_eq!(b.v.cfg.offboard_loss_ms, 2500);
        // Inside PX4's range but below three ticks (100 ms each here): a
        // timeout that would fail offboard every tick is refused.
        for short in [0.0, 0.2] {
            let r = b.send(GCS, &set("COM_OF_LOSS_T", short));
            assert!(
                matches!(&r[0], MavMessage::PARAM_ERROR(e) if e.error == MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE),
                "{short}: {r:?}"
            );
        }
        let r = b.send(GCS, &set("COM_OF_LOSS_T", 0.3));
        assert!(matches!(&r[..], [MavMessage::PARAM_VALUE(v)] if v.param_value == 0.3));
        assert_eq!(b.v.cfg.offboard_loss_ms, 300);
    }

    /// COM_OBL_RC_ACT is an INT32, byte for byte in PARAM_VALUE as a PX4
    /// sends it; set as an INT32 (or a whole REAL32), one of the actions
    /// this vehicle flies.
    #[test]
    fn an_int32_parameter_is_typed_and_encoded_byte_for_byte() {
        let mut b = Harness::new(false);
        let read = PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: "COM_OBL_RC_ACT".into(),
        };
        let r = b.send(GCS, &read);
        assert!(
            matches!(&r[..], [MavMessage::PARAM_VALUE(v)]
                if v.param_type == MavParamType::MAV_PARAM_TYPE_INT32 && v.param_value.to_bits() == 5),
            "{r:?}"
        );
        let set = |value: f32, param_type| PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: "COM_OBL_RC_ACT".into(),
            param_type,
        };
        let r = b.send(
            GCS,
            &set(f32::from_bits(4), MavParamType::MAV_PARAM_TYPE_INT32),
        );
        assert!(matches!(&r[..], [MavMessage::PARAM_VALUE(v)] if v.param_value.to_bits() == 4));
        assert_eq!(b.v.cfg.offboard_loss_action, LossAction::Land);
        b.send(GCS, &set(3.0, MavParamType::MAV_PARAM_TYPE_REAL32));
        assert_eq!(b.v.cfg.offboard_loss_action, LossAction::ReturnToLaunch);
        let r = b.send(
            GCS,
            &set(f32::from_bits(0), MavParamType::MAV_PARAM_TYPE_INT32),
        );
        assert!(
            matches!(&r[..], [MavMessage::PARAM_ERROR(e), MavMessage::STATUSTEXT(_), MavMessage::PARAM_VALUE(_)]
                if e.error == MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE),
            "{r:?}"
        );
        assert_eq!(b.v.cfg.offboard_loss_action, LossAction::ReturnToLaunch);
    }

    /// MIS_TAKEOFF_ALT within the band: a takeoff then climbs there (an
    /// episode begins, since the world flies); outside the band, refused.
    #[test]
    fn mis_takeoff_alt_sets_where_a_takeoff_climbs() {
        use runtime::link::mavlink::dialects::common::MavCmd;
        let mut b = Harness::new(false);
        let set = |value: f32| PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: "MIS_TAKEOFF_ALT".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        };
        // The world's start level: where the takeoff's climb ends.
        let start = b.v.world().uav_position().z as f32;
        let r = b.send(GCS, &set(500.0));
        assert!(matches!(&r[0], MavMessage::PARAM_ERROR(_)), "{r:?}");
        let r = b.send(GCS, &set(start + 10.0));
        assert!(matches!(&r[..], [MavMessage::PARAM_VALUE(v)] if v.param_value == start + 10.0));
        b.result(GCS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        b.take_off(GCS);
        for _ in 0..5 {
            b.tick();
        }
        assert_eq!(-b.here()[2], start + 10.0);
    }
}
