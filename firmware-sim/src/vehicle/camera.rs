//! The downward camera's pictures for the tracking firmware (`tfdqn sitl
//! run --sensor camera`): each tick in offboard, the frame
//! `world::camera` draws at the vehicle's true pose goes to every onboard
//! peer over MAVLink's image transmission protocol (`runtime::link::image`: one
//! DATA_TRANSMISSION_HANDSHAKE, then its ENCAPSULATED_DATA packets, in
//! datagrams of their own before the tick's telemetry), from the camera
//! component, and the camera's LANDING_TARGET carries no position: it is
//! the frame's stamp. The firmware finds the target in the frame itself.
//! The camera is the one `perception::CameraSensor` renders for `tfdqn
//! eval --sensor camera`: the same look, traffic and frames, from the
//! episode's seed.

use runtime::link::image::{handshake_for, packet_of};
use world::camera::{Camera, CameraSpec, Frame};
use world::World;

use super::output::Sender;
use super::{Datagram, Mode, Outgoing, Vehicle, DATAGRAM_CAPACITY};
use crate::peers::PeerKind;

/// The episode's camera and its latest frame.
#[derive(Debug)]
pub(super) struct CameraFeed {
    camera: Camera,
    frame: Frame,
    /// The world tick the traffic has driven to.
    driven_to: u32,
}

impl CameraFeed {
    /// The camera `spec` for the episode `world` was just reset to with
    /// `seed`.
    pub(super) fn new(spec: CameraSpec, world: &World, seed: u64) -> CameraFeed {
        CameraFeed {
            camera: Camera::new(spec, world, seed),
            frame: Frame::default(),
            driven_to: world.tick(),
        }
    }

    /// The frame at the world's state now, the traffic driven on to its
    /// tick first (once a tick, as the world asks its sensor), taken out
    /// of the feed: hand it back with [`CameraFeed::put_back`] so that the
    /// next frame reuses its buffer.
    fn render(&mut self, world: &World) -> Frame {
        while self.driven_to < world.tick() {
            self.camera.step(world);
            self.driven_to += 1;
        }
        self.camera.render(world, &mut self.frame);
        std::mem::take(&mut self.frame)
    }

    fn put_back(&mut self, frame: Frame) {
        self.frame = frame;
    }
}

/// Frames of one datagram: as many as fit the vehicle's datagram.
const FRAMES_PER_DATAGRAM: usize = DATAGRAM_CAPACITY / runtime::link::MAX_FRAME_LEN;

impl Vehicle {
    /// The camera for the episode the world was just reset to with `seed`,
    /// when the vehicle sends frames.
    pub(super) fn camera_for(
        cfg_camera: Option<CameraSpec>,
        world: &World,
        seed: u64,
    ) -> Option<CameraFeed> {
        cfg_camera.map(|spec| CameraFeed::new(spec, world, seed))
    }

    /// This tick's frame for each onboard peer, in datagrams of its own,
    /// appended to `out` (before the tick's telemetry), while the vehicle
    /// flies in offboard: only a controller that flies it decides on
    /// frames, and on a slow line (a UART) the set-up and the takeoff's
    /// climb go faster without them. The tick that engages offboard was
    /// sent without its frame; the controller waits for it, and the tick
    /// sent again (lockstep) or the next one brings one.
    pub(super) fn push_frames(&mut self, out: &mut Outgoing) {
        if self.mode != Mode::Offboard {
            return;
        }
        let Some(feed) = self.camera.as_mut() else {
            return;
        };
        let frame = feed.render(&self.world);
        self.send_frames(&frame, out);
        if let Some(feed) = self.camera.as_mut() {
            feed.put_back(frame);
        }
    }

    /// `frame` to each onboard peer, in datagrams of its own.
    fn send_frames(&mut self, frame: &Frame, out: &mut Outgoing) {
        let Some(handshake) = handshake_for(frame.side) else {
            return;
        };
        let pixels = &frame.pixels;
        let packets = usize::from(handshake.packets);
        for i in 0..self.peers.len() {
            if self.peers.get(i).kind != PeerKind::Onboard {
                continue;
            }
            let addr = self.peers.get(i).addr;
            let mut d = Datagram::new();
            self.send_frame(i, Sender::Camera, &mut d, |enc, out| {
                enc.push(&handshake, out)
            });
            let mut in_datagram = 1;
            for seq in 0..packets {
                if in_datagram == FRAMES_PER_DATAGRAM {
                    out.push((addr, std::mem::take(&mut d)));
                    in_datagram = 0;
                }
                if let Some(p) = packet_of(pixels, seq) {
                    self.send_frame(i, Sender::Camera, &mut d, |enc, out| enc.push(&p, out));
                    in_datagram += 1;
                }
            }
            out.push((addr, d));
            self.counters.frames_to_firmware += 1;
        }
    }
}
