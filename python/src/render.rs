//! A top-down picture of the world for `render_mode="rgb_array"`.
//!
//! North up, the arena square filling the frame: roads dark grey, buildings
//! grey (moving ones brown), the camera's footprint as a green outline, the
//! target red, the UAV blue. Pixels only, no fonts: a frame costs well under
//! a millisecond at 256 x 256, so it can be recorded every tick.

use nalgebra::Vector2;
use world::World;

/// Side of a frame, pixels, when the caller gives none.
pub const DEFAULT_SIDE_PX: usize = 256;
/// Largest frame side accepted, pixels (a 4096 x 4096 frame is 48 MiB).
pub const MAX_SIDE_PX: usize = 4096;

const BACKGROUND: [u8; 3] = [236, 236, 228];
const ROAD: [u8; 3] = [96, 96, 96];
const BUILDING: [u8; 3] = [150, 150, 160];
const MOVING_BUILDING: [u8; 3] = [150, 110, 70];
const FOOTPRINT: [u8; 3] = [30, 160, 60];
const TARGET: [u8; 3] = [220, 30, 30];
const UAV: [u8; 3] = [30, 70, 220];

/// An RGB frame, row-major, `side` x `side` x 3.
struct Canvas {
    side: usize,
    px_per_m: f64,
    rgb: Vec<u8>,
}

impl Canvas {
    fn new(side: usize, arena_m: f64) -> Canvas {
        let mut rgb = vec![0; side * side * 3];
        for px in rgb.chunks_exact_mut(3) {
            px.copy_from_slice(&BACKGROUND);
        }
        Canvas {
            side,
            px_per_m: side as f64 / arena_m.max(1e-9),
            rgb,
        }
    }

    /// The pixel (column, row) of a world point; north is up.
    fn to_px(&self, p: Vector2<f64>) -> (f64, f64) {
        (p.x * self.px_per_m, self.side as f64 - p.y * self.px_per_m)
    }

    fn put(&mut self, col: i64, row: i64, color: [u8; 3]) {
        let side = self.side as i64;
        if (0..side).contains(&col) && (0..side).contains(&row) {
            let i = (row as usize * self.side + col as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&color);
        }
    }

    fn disc(&mut self, centre: Vector2<f64>, radius_m: f64, min_px: f64, color: [u8; 3]) {
        let (cx, cy) = self.to_px(centre);
        let r = (radius_m * self.px_per_m).max(min_px);
        let (lo_r, hi_r) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        let (lo_c, hi_c) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        for row in lo_r..=hi_r {
            for col in lo_c..=hi_c {
                let (dx, dy) = (col as f64 + 0.5 - cx, row as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(col, row, color);
                }
            }
        }
    }

    fn line(&mut self, a: Vector2<f64>, b: Vector2<f64>, color: [u8; 3]) {
        let ((ax, ay), (bx, by)) = (self.to_px(a), self.to_px(b));
        let n = (bx - ax).abs().max((by - ay).abs()).ceil().clamp(1.0, 1e5) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (ax + (bx - ax) * t, ay + (by - ay) * t);
            self.put(x.floor() as i64, y.floor() as i64, color);
        }
    }
}

/// The frame of `world` now, `side` x `side` x 3 bytes.
pub fn frame(world: &World, side: usize) -> Vec<u8> {
    let s = world.scenario();
    let mut c = Canvas::new(side, s.side_m);
    let nodes = s.roads.nodes();
    for e in s.roads.edges() {
        c.line(nodes[e.a], nodes[e.b], ROAD);
    }
    for (now, o) in world.obstacles().iter().zip(world.layout()) {
        let color = if o.is_dynamic() {
            MOVING_BUILDING
        } else {
            BUILDING
        };
        c.disc(now.center, now.radius_m, 1.0, color);
    }
    let uav = world.uav_position();
    let half = s.fov.half_width_m(uav.z);
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .map(|(sx, sy)| Vector2::new(uav.x + sx * half, uav.y + sy * half));
    // The footprint's bounding square (the footprint itself for square
    // cameras, the disk's enclosing square for round ones).
    for k in 0..4 {
        c.line(corners[k], corners[(k + 1) % 4], FOOTPRINT);
    }
    c.disc(world.target_position().xy(), 0.0, 3.0, TARGET);
    c.disc(uav.xy(), 0.0, 3.0, UAV);
    c.rgb
}
