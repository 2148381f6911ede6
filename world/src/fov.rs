//! The camera's field of view: the paper's visibility test `V`.

use nalgebra::Vector3;

/// Shape of the ground footprint of the downward camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FootprintShape {
    /// A square of side `d_FOV`, axis-aligned: the paper's equation (with its sign typo fixed).
    Square,
    /// A disk of diameter `d_FOV`: the paper's text and figure.
    Disk,
}

/// The field of view: `d_FOV = 2 z tan(theta)`.
///
/// `tan(theta)` is computed once, here: the world asks for the footprint
/// several times a step, and the tangent was a tenth of a step's time
/// (`perf` on `tfdqn bench world`). The fields are private so that the
/// tangent cannot drift from the angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fov {
    half_angle_rad: f64,
    tan_half_angle: f64,
    shape: FootprintShape,
}

impl Fov {
    /// A camera cone of half-angle `half_angle_rad` (radians) and its footprint's shape.
    pub fn new(half_angle_rad: f64, shape: FootprintShape) -> Self {
        Self {
            half_angle_rad,
            tan_half_angle: half_angle_rad.tan(),
            shape,
        }
    }

    /// Half-angle `theta` of the camera cone, radians.
    pub fn half_angle_rad(&self) -> f64 {
        self.half_angle_rad
    }

    /// The footprint's shape.
    pub fn shape(&self) -> FootprintShape {
        self.shape
    }

    /// Half the footprint width (`d_FOV / 2 = z tan(theta)`) at altitude `alt_m`.
    pub fn half_width_m(&self, alt_m: f64) -> f64 {
        alt_m.max(0.0) * self.tan_half_angle
    }

    /// Whether a ground point at `target` lies inside the footprint of a camera at `uav`.
    pub fn covers(&self, uav: &Vector3<f64>, target: &Vector3<f64>) -> bool {
        let half = self.half_width_m(uav.z);
        let dx = target.x - uav.x;
        let dy = target.y - uav.y;
        match self.shape {
            FootprintShape::Square => dx.abs() <= half && dy.abs() <= half,
            FootprintShape::Disk => dx * dx + dy * dy <= half * half,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fov_width_at_several_altitudes() {
        let fov = Fov::new(30f64.to_radians(), FootprintShape::Square);
        // tan(30 deg) = 0.57735...
        for (alt, expected) in [
            (0.0, 0.0),
            (10.0, 5.773_502_7),
            (30.0, 17.320_508),
            (60.0, 34.641_016),
        ] {
            assert!((fov.half_width_m(alt) - expected).abs() < 1e-6, "alt {alt}");
        }
    }

    #[test]
    fn square_and_disk_differ_at_the_corner() {
        let uav = Vector3::new(0.0, 0.0, 10.0);
        let half = 10.0 * 30f64.to_radians().tan();
        let corner = Vector3::new(half * 0.9, half * 0.9, 0.0);
        let edge = Vector3::new(half * 0.99, 0.0, 0.0);
        let outside = Vector3::new(half * 1.01, 0.0, 0.0);
        let sq = Fov::new(30f64.to_radians(), FootprintShape::Square);
        let disk = Fov::new(30f64.to_radians(), FootprintShape::Disk);
        assert!(sq.covers(&uav, &corner));
        assert!(!disk.covers(&uav, &corner));
        assert!(sq.covers(&uav, &edge) && disk.covers(&uav, &edge));
        assert!(!sq.covers(&uav, &outside) && !disk.covers(&uav, &outside));
        // Higher altitude widens the footprint.
        let high = Vector3::new(0.0, 0.0, 20.0);
        assert!(sq.covers(&high, &outside) && disk.covers(&high, &outside));
    }
}
