//! The camera on board: the frames the vehicle's camera (component 100)
//! sends over MAVLink's image transmission protocol (`link::image`), the
//! car detector run on them, and the association that says which car is
//! the target (`Belief::take`, on the flashed road map).
//!
//! Without a camera ([`Firmware::set_camera`] never called) the camera's
//! LANDING_TARGET says where the target is, as it always has. With one,
//! the camera sends each frame (a DATA_TRANSMISSION_HANDSHAKE, then its
//! ENCAPSULATED_DATA packets) and then a LANDING_TARGET stamped with the
//! frame's time and no position (`position_valid` 0): the stamp says
//! which tick the frame is of. A stamp whose frame is not whole yet waits
//! for the frame's last packet (a reordering link); with tick reports the
//! tick waits for both, as it waits for any camera report. When the tick
//! is decided the frame is detected at the vehicle's altitude (the
//! footprint its `TRK_FOV_RAD` gives) and the cars found are judged by
//! the camera's own belief, exactly as `perception::CameraSensor` judges
//! them in `tfdqn eval --sensor camera`.

use mavlink::dialects::common::{DATA_TRANSMISSION_HANDSHAKE_DATA, ENCAPSULATED_DATA_DATA};

use super::{Firmware, Outbox};
use crate::belief::{Belief, Clutter};
use crate::detector::{Detections, Detector};
use crate::link::image::ImageReceiver;
use crate::perception::Perception;

/// What a flight controller with a camera gives the firmware: the
/// detector (from its own blob), the buffers it works in, and the
/// association's belief and clutter.
#[derive(Debug)]
pub struct OnboardCamera<'a> {
    /// The car detector.
    pub detector: Detector<'a>,
    /// The frame buffer: the largest frame taken is this many pixels.
    pub frame: &'a mut [u8],
    /// The detector's scratch, at least [`Detector::scratch_len`].
    pub scratch: &'a mut [i8],
    /// The association's belief storage and settings
    /// ([`Belief::unplaced`]): spread on the flashed road map by each
    /// flight's fence.
    pub belief: &'a mut Belief,
    /// The other cars the association expects.
    pub clutter: Clutter,
}

/// Why [`Firmware::set_camera`] refused a camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraError {
    /// The detector's scratch is smaller than it declares.
    ScratchTooSmall {
        /// Bytes given.
        given: usize,
        /// Bytes the detector declares.
        needed: usize,
    },
    /// No road map is flashed: the association needs one.
    NoRoadMap,
}

impl core::fmt::Display for CameraError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CameraError::ScratchTooSmall { given, needed } => write!(
                f,
                "the detector needs {needed} bytes of scratch, given {given}"
            ),
            CameraError::NoRoadMap => write!(
                f,
                "a camera needs the road map flashed first: the association judges cars on it"
            ),
        }
    }
}

/// The camera service's state.
#[derive(Debug)]
pub(super) struct Eyes<'a> {
    detector: Detector<'a>,
    receiver: ImageReceiver<'a>,
    scratch: &'a mut [i8],
    pub(super) belief: &'a mut Belief,
    clutter: Clutter,
    found: Detections,
    /// A stamp that came before its frame was whole.
    awaiting: Option<u32>,
}

impl<'a> Eyes<'a> {
    pub(super) fn new(camera: OnboardCamera<'a>) -> Eyes<'a> {
        Eyes {
            detector: camera.detector,
            receiver: ImageReceiver::new(camera.frame),
            scratch: camera.scratch,
            belief: camera.belief,
            clutter: camera.clutter,
            found: Detections::new(),
            awaiting: None,
        }
    }
}

impl<'a> Firmware<'a> {
    /// Flies with a camera on board (module docs): the vehicle's frames
    /// are detected here and the target picked by the association, in
    /// place of the camera's LANDING_TARGET positions. Call it after
    /// [`Firmware::set_road_map`].
    pub fn set_camera(&mut self, camera: OnboardCamera<'a>) -> Result<(), CameraError> {
        let needed = camera.detector.scratch_len();
        if camera.scratch.len() < needed {
            return Err(CameraError::ScratchTooSmall {
                given: camera.scratch.len(),
                needed,
            });
        }
        if !self.roads.flashed() {
            return Err(CameraError::NoRoadMap);
        }
        self.eyes = Some(Eyes::new(camera));
        Ok(())
    }

    pub(super) fn on_image_handshake(&mut self, h: &DATA_TRANSMISSION_HANDSHAKE_DATA) {
        let Some(eyes) = self.eyes.as_mut() else {
            self.port.counters.rx.ignored += 1;
            return;
        };
        // Refused or not, the frame before is gone; the count says why.
        let _ = eyes
            .receiver
            .on_handshake(h, &mut self.port.counters.images);
    }

    pub(super) fn on_image_packet(
        &mut self,
        now_ms: u64,
        p: &ENCAPSULATED_DATA_DATA,
        out: &mut Outbox,
    ) {
        let Some(eyes) = self.eyes.as_mut() else {
            self.port.counters.rx.ignored += 1;
            return;
        };
        if eyes.receiver.on_packet(p, &mut self.port.counters.images) {
            if let Some(time_ms) = eyes.awaiting.take() {
                let frame_id = eyes.receiver.frame_id();
                self.ticks.camera_frame(time_ms, frame_id);
                self.try_decide(now_ms, out);
            }
        }
    }

    /// A LANDING_TARGET with a camera on board: the stamp of the frame
    /// just sent. The frame's id when it is whole (the tick's camera
    /// report is in); else the stamp waits for the frame's last packet.
    pub(super) fn on_frame_stamp(&mut self, time_ms: u32) -> Option<u32> {
        let eyes = self.eyes.as_mut()?;
        if eyes.receiver.whole().is_some() {
            eyes.awaiting = None;
            Some(eyes.receiver.frame_id())
        } else {
            eyes.awaiting = Some(time_ms);
            None
        }
    }

    /// Frame `frame_id` detected and judged: `p.target_from_uav_m` becomes
    /// the car the association takes for the target, or `None` (and
    /// counted `missing` when the buffer holds another frame by now).
    pub(super) fn look(&mut self, p: &mut Perception, frame_id: u32) {
        p.target_from_uav_m = None;
        let Some(eyes) = self.eyes.as_mut() else {
            return;
        };
        let whole = eyes
            .receiver
            .whole()
            .filter(|_| eyes.receiver.frame_id() == frame_id);
        let Some((pixels, side)) = whole else {
            self.port.counters.images.missing += 1;
            return;
        };
        let footprint_m = 2.0 * p.vehicle.fov_half_width_m(p.uav_m[2]);
        if eyes
            .detector
            .detect(pixels, side, footprint_m, eyes.scratch, &mut eyes.found)
            .is_err()
        {
            self.port.counters.images.undetected += 1;
            return;
        }
        if let Some(map) = self.roads.placed_map() {
            eyes.belief.take(&map, p, &eyes.found, &eyes.clutter);
        }
    }

    /// A fence placed the flashed map: a new flight (or the first placing)
    /// spreads the association's belief afresh, as the policy's.
    pub(super) fn camera_on_fence(&mut self, spread: bool) {
        if let (Some(eyes), Some(map)) = (self.eyes.as_mut(), self.roads.placed_map()) {
            if spread {
                eyes.belief.reset(&map);
            }
        }
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use crate::belief::BeliefConfig;
    use crate::link::firmware::harness::{setpoints, Harness};
    use crate::link::firmware::{FirmwareConfig, Phase};
    use crate::link::image::{handshake_for, packet_of, packets_for};
    use crate::roadmap::lattice_map;

    const SIDE: usize = 32;

    fn leak<T>(v: std::vec::Vec<T>) -> &'static mut [T] {
        std::boxed::Box::leak(v.into_boxed_slice())
    }

    fn camera(scratch: usize) -> OnboardCamera<'static> {
        let bytes = include_bytes!("../../../../policies/detector.tfdet");
        let detector = Detector::load(bytes).unwrap();
        OnboardCamera {
            scratch: leak(std::vec![0i8; scratch.min(detector.scratch_len())]),
            detector,
            frame: leak(std::vec![0u8; SIDE * SIDE]),
            belief: std::boxed::Box::leak(std::boxed::Box::new(Belief::unplaced(
                BeliefConfig::for_speeds(0.5, 1.5),
            ))),
            clutter: Clutter::default(),
        }
    }

    /// A firmware with a road map and a camera, tracking (a PX4 without
    /// `TRK_*` parameters: no tick reports, so a tick is decided when its
    /// position comes).
    fn tracking() -> Harness {
        let mut b = Harness::new(FirmwareConfig::default());
        b.fw.set_road_map(leak(lattice_map(100.0, 5))).unwrap();
        b.fw.set_camera(camera(usize::MAX)).unwrap();
        let cfg = FirmwareConfig::default();
        b.heartbeat(
            mavlink::dialects::common::MavAutopilot::MAV_AUTOPILOT_PX4,
            0,
            false,
        );
        b.poll(cfg.params_timeout_ms);
        b.fence_count(0);
        b.ack(mavlink::dialects::common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        b.ack(mavlink::dialects::common::MavCmd::MAV_CMD_NAV_TAKEOFF);
        b.heartbeat(
            mavlink::dialects::common::MavAutopilot::MAV_AUTOPILOT_PX4,
            crate::link::wire::px4::custom_mode(crate::link::wire::px4::MAIN_OFFBOARD, 0),
            true,
        );
        assert_eq!(b.fw.phase(), Phase::Tracking);
        b
    }

    /// Sends packets `seqs` of a grey frame.
    fn packets(b: &mut Harness, seqs: core::ops::Range<usize>) {
        let pixels = std::vec![90u8; SIDE * SIDE];
        for seq in seqs {
            b.from(true, &packet_of(&pixels, seq).unwrap());
        }
    }

    /// A camera needs a flashed road map and the detector's whole scratch.
    #[test]
    fn a_camera_without_a_road_map_or_scratch_is_refused() {
        let mut b = Harness::new(FirmwareConfig::default());
        assert_eq!(
            b.fw.set_camera(camera(usize::MAX)).unwrap_err(),
            CameraError::NoRoadMap
        );
        b.fw.set_road_map(leak(lattice_map(100.0, 5))).unwrap();
        let e = b.fw.set_camera(camera(16)).unwrap_err();
        assert!(
            matches!(e, CameraError::ScratchTooSmall { given: 16, .. }),
            "{e:?}"
        );
        assert!(e.to_string().contains("scratch"), "{e}");
    }

    /// The frame, then its stamp, then the tick's position: the tick is
    /// decided on the frame. A stamp before the frame's last packet waits
    /// for it; a tick decided before its frame came whole is decided
    /// without it and counted.
    #[test]
    fn a_tick_is_decided_on_its_frame_once_the_frame_is_whole() {
        let mut b = tracking();
        let n = packets_for(SIDE);
        b.from(true, &handshake_for(SIDE).unwrap());
        packets(&mut b, 0..n);
        b.camera(1000, None);
        assert_eq!(setpoints(&b.position(1000, [50.0, 50.0, 20.0])).len(), 1);
        let c = b.fw.counters();
        assert_eq!(
            (c.images.begun, c.images.whole, c.images.missing),
            (1, 1, 0)
        );
        assert_eq!(c.camera_unmatched, 0);
        // The next frame's stamp comes before its last packet.
        b.from(true, &handshake_for(SIDE).unwrap());
        packets(&mut b, 0..n - 1);
        b.camera(1100, None);
        packets(&mut b, n - 1..n);
        assert_eq!(setpoints(&b.position(1100, [50.0, 50.0, 20.0])).len(), 1);
        assert_eq!(b.fw.counters().camera_unmatched, 0, "the stamp waited");
        // A frame replaced before it is whole: its tick has no frame.
        b.from(true, &handshake_for(SIDE).unwrap());
        packets(&mut b, 0..2);
        b.camera(1200, None);
        b.from(true, &handshake_for(SIDE).unwrap());
        b.position(1200, [50.0, 50.0, 20.0]);
        let c = b.fw.counters();
        assert_eq!(c.images.broken, 1);
        assert_eq!(c.camera_unmatched, 1, "decided on the stale report");
        assert_eq!(c.decisions, 3);
        // A frame stamped, then replaced by the next before its tick is
        // decided: the tick is not decided on the other frame.
        packets(&mut b, 0..n);
        b.camera(1300, None);
        b.from(true, &handshake_for(SIDE).unwrap());
        packets(&mut b, 0..n);
        b.position(1300, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().images.missing, 1);
        assert_eq!(b.fw.counters().decisions, 4);
    }
}
