//! A geom's shape summarized in its body's frame: type, half-extents along the geom's own axes,
//! center and orientation (from `pos`/`quat`/... or `fromto`), and mass. Used for the node
//! attributes A(u) and for placing new limbs.

use super::doc::ElementRef;
use super::error::Result;
use super::view::{View, bad};
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// The geom types the body graph understands; others are kept but opaque.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// `sphere`.
    Sphere,
    /// `capsule`.
    Capsule,
    /// `ellipsoid`.
    Ellipsoid,
    /// `cylinder`.
    Cylinder,
    /// `box`.
    Box,
    /// `mesh`, `plane`, `hfield`, `sdf`: kept, treated as opaque.
    Other,
}

impl Shape {
    /// Parses an MJCF geom type.
    pub fn parse(s: &str) -> Shape {
        match s {
            "sphere" => Shape::Sphere,
            "capsule" => Shape::Capsule,
            "ellipsoid" => Shape::Ellipsoid,
            "cylinder" => Shape::Cylinder,
            "box" => Shape::Box,
            _ => Shape::Other,
        }
    }

    /// The MJCF name.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Sphere => "sphere",
            Shape::Capsule => "capsule",
            Shape::Ellipsoid => "ellipsoid",
            Shape::Cylinder => "cylinder",
            Shape::Box => "box",
            Shape::Other => "other",
        }
    }

    /// Index for a one-hot code (0..6).
    pub fn index(self) -> usize {
        self as usize
    }
}

/// A geom in its body's frame.
#[derive(Debug, Clone)]
pub struct GeomInfo {
    /// The shape.
    pub shape: Shape,
    /// Half-extents along the geom frame's x, y, z.
    pub extents: [f64; 3],
    /// Center in the body frame.
    pub pos: Vector3<f64>,
    /// Orientation of the geom frame in the body frame.
    pub rot: UnitQuaternion<f64>,
    /// Mass (from `mass`, else density × volume).
    pub mass: f64,
}

impl GeomInfo {
    /// Reads a `<geom>` through the view (defaults applied).
    pub fn read(view: &View, e: ElementRef) -> Result<GeomInfo> {
        let shape = Shape::parse(view.get(e, "type").unwrap_or("sphere"));
        let size = view.nums(e, "size")?.unwrap_or_default();
        let s = |i: usize| size.get(i).copied().unwrap_or(0.0);
        let fromto = view.nums(e, "fromto")?.filter(|_| shape != Shape::Sphere);
        let has_fromto = fromto.is_some();
        let (pos, rot, half) = match fromto {
            Some(ft) => from_to(e, &ft)?,
            None => (view.pos(e)?, view.orientation(e)?, s(1)),
        };
        let extents = match shape {
            Shape::Sphere => [s(0); 3],
            Shape::Capsule => [s(0), s(0), half + s(0)],
            Shape::Cylinder => [s(0), s(0), half],
            Shape::Ellipsoid | Shape::Box if has_fromto => [s(0), s(1).max(s(0)), half],
            Shape::Ellipsoid | Shape::Box => [s(0), s(1), s(2)],
            Shape::Other => [s(0).max(0.01), s(1).max(0.01), s(2).max(0.01)],
        };
        let mut g = GeomInfo { shape, extents, pos, rot, mass: 0.0 };
        g.mass = match view.nums(e, "mass")? {
            Some(m) if !m.is_empty() => m[0],
            _ => view.nums(e, "density")?.and_then(|d| d.first().copied()).unwrap_or(1000.0) * g.volume(),
        };
        Ok(g)
    }

    /// A body's primary geom: the first whose shape the graph understands, else its first geom.
    pub fn primary(view: &View, body: ElementRef) -> Result<Option<GeomInfo>> {
        let geoms = body.elements().into_iter().filter(|e| e.tag() == "geom");
        let geoms: Vec<GeomInfo> = geoms.map(|g| GeomInfo::read(view, g)).collect::<Result<_>>()?;
        Ok(geoms.iter().find(|g| g.shape != Shape::Other).or(geoms.first()).cloned())
    }

    /// Volume of the shape.
    pub fn volume(&self) -> f64 {
        let [a, b, c] = self.extents;
        match self.shape {
            Shape::Sphere | Shape::Ellipsoid | Shape::Other => 4.0 / 3.0 * PI * a * b * c,
            Shape::Capsule => PI * a * a * 2.0 * (c - a) + 4.0 / 3.0 * PI * a.powi(3),
            Shape::Cylinder => PI * a * a * 2.0 * c,
            Shape::Box => 8.0 * a * b * c,
        }
    }

    /// The geom's long axis in the body frame (z for capsules and cylinders).
    pub fn main_axis(&self) -> Vector3<f64> {
        self.rot * Vector3::ith(self.main_index(), 1.0)
    }

    /// Half-length along the main axis.
    pub fn half_length(&self) -> f64 {
        match self.shape {
            Shape::Capsule | Shape::Cylinder => self.extents[2],
            _ => self.extents.iter().copied().fold(0.0, f64::max),
        }
    }

    /// Index of the geom-frame axis the limb runs along (z for capsules and cylinders).
    pub fn main_index(&self) -> usize {
        match self.shape {
            Shape::Capsule | Shape::Cylinder => 2,
            _ => (0..3).max_by(|&i, &j| self.extents[i].total_cmp(&self.extents[j])).unwrap_or(2),
        }
    }

    /// The limb half-length a design space bounds: a capsule's cylinder part, else the main extent.
    pub fn limb_length(&self) -> f64 {
        match self.shape {
            Shape::Capsule => self.extents[2] - self.extents[0],
            _ => self.extents[self.main_index()],
        }
    }

    /// The limb radii a design space bounds: the extents across the main axis.
    pub fn limb_radii(&self) -> Vec<f64> {
        match self.shape {
            Shape::Capsule | Shape::Cylinder | Shape::Sphere => vec![self.extents[0]],
            _ => (0..3).filter(|&i| i != self.main_index()).map(|i| self.extents[i]).collect(),
        }
    }

    /// The far end of the geom along its main axis, pointing away from the body origin.
    pub fn tip(&self) -> Vector3<f64> {
        let axis = self.main_axis();
        let sign = if axis.dot(&self.pos) < 0.0 { -1.0 } else { 1.0 };
        self.pos + axis * (sign * self.half_length())
    }

    /// The point of the surface at `t` ∈ [-1, 1] of the way along the main axis (−1 and 1 are its
    /// ends), on the side `side` points to (body frame; only its part across the main axis
    /// counts), and the outward normal there; `None` when `side` runs along the axis. Capsules and
    /// cylinders are exact, other shapes their bounding ellipsoid. A uniform `t` spreads points
    /// along a long torso, where a ray from the center ([`GeomInfo::surface_point`]) hits its
    /// middle for almost every direction.
    pub fn surface_at(&self, t: f64, side: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let axis = self.main_axis();
        let across = (side - axis * side.dot(&axis)).try_normalize(1e-9)?;
        let t = t.clamp(-1.0, 1.0);
        match self.shape {
            Shape::Capsule | Shape::Cylinder => {
                let (r, c) = (self.extents[0], self.extents[2]);
                let x = t * c;
                let straight = if self.shape == Shape::Capsule { (c - r).max(0.0) } else { c };
                if x.abs() <= straight {
                    return Some((self.pos + axis * x + across * r, across));
                }
                let cap = self.pos + axis * (straight * t.signum());
                let u = x.abs() - straight;
                let p = self.pos + axis * x + across * (r * r - u * u).max(0.0).sqrt();
                Some((p, (p - cap).try_normalize(1e-12).unwrap_or(axis * t.signum())))
            }
            _ => {
                let m = self.main_index();
                let ext = self.extents.map(|x| x.max(1e-6));
                let local = self.rot.inverse() * across;
                let k = (0..3).filter(|&i| i != m).map(|i| (local[i] / ext[i]).powi(2)).sum::<f64>().sqrt();
                let mut p = local * ((1.0 - t * t).max(0.0).sqrt() / k.max(1e-12));
                p[m] = t * ext[m];
                let n = Vector3::new(p.x / ext[0].powi(2), p.y / ext[1].powi(2), p.z / ext[2].powi(2));
                let n = n.try_normalize(1e-12).unwrap_or(local);
                Some((self.pos + self.rot * p, self.rot * n))
            }
        }
    }

    /// A point on the geom's surface (approximated by its bounding ellipsoid) in direction `dir`
    /// (body frame) from the center.
    pub fn surface_point(&self, dir: &Vector3<f64>) -> Vector3<f64> {
        let local = self.rot.inverse() * dir;
        let [a, b, c] = self.extents.map(|x| x.max(1e-6));
        let k = ((local.x / a).powi(2) + (local.y / b).powi(2) + (local.z / c).powi(2)).sqrt();
        if k < 1e-12 { self.pos } else { self.pos + dir / k }
    }
}

fn from_to(e: ElementRef, ft: &[f64]) -> Result<(Vector3<f64>, UnitQuaternion<f64>, f64)> {
    if ft.len() < 6 {
        return Err(bad(e, "fromto", e.attr("fromto").unwrap_or(""), "expected 6 numbers"));
    }
    let a = Vector3::new(ft[0], ft[1], ft[2]);
    let b = Vector3::new(ft[3], ft[4], ft[5]);
    let d = b - a;
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &d)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
    Ok(((a + b) / 2.0, rot, d.norm() / 2.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geom(shape: Shape, extents: [f64; 3], rot: UnitQuaternion<f64>) -> GeomInfo {
        GeomInfo { shape, extents, pos: Vector3::new(0.1, 0.0, 0.0), rot, mass: 1.0 }
    }

    fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
        (a - b).norm() < 1e-9
    }

    #[test]
    fn surface_points_run_along_a_capsule_and_round_its_ends() {
        // A torso along x: fromto -0.5 0 0 0.5 0 0 shifted by 0.1, radius 0.05.
        let along_x = UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::x()).unwrap();
        let g = geom(Shape::Capsule, [0.05, 0.05, 0.55], along_x);
        let (p, n) = g.surface_at(0.0, &Vector3::new(0.3, 0.0, -1.0)).unwrap();
        assert!(close(p, Vector3::new(0.1, 0.0, -0.05)) && close(n, -Vector3::z()), "{p} {n}");
        let (p, n) = g.surface_at(-0.5, &Vector3::z()).unwrap();
        assert!(close(p, Vector3::new(0.1 - 0.275, 0.0, 0.05)) && close(n, Vector3::z()), "{p} {n}");
        let (p, n) = g.surface_at(1.0, &Vector3::z()).unwrap();
        assert!(close(p, Vector3::new(0.65, 0.0, 0.0)) && close(n, Vector3::x()), "the far end: {p} {n}");
        let (p, n) = g.surface_at(0.95, &Vector3::z()).unwrap();
        let cap = Vector3::new(0.6, 0.0, 0.0);
        assert!(((p - cap).norm() - 0.05).abs() < 1e-9 && close(n, (p - cap) / 0.05), "on the cap: {p} {n}");
        assert!(g.surface_at(0.2, &Vector3::x()).is_none(), "a side along the axis has no point");
    }

    #[test]
    fn surface_points_of_an_ellipsoid_lie_on_it_with_outward_normals() {
        let g = geom(Shape::Ellipsoid, [0.3, 0.1, 0.05], UnitQuaternion::from_euler_angles(0.2, -0.4, 0.9));
        for (i, t) in [-0.9, -0.3, 0.0, 0.6, 0.99].into_iter().enumerate() {
            let side = Vector3::new(0.3 * i as f64 - 0.5, 1.0, -0.7);
            let (p, n) = g.surface_at(t, &side).unwrap();
            let local = g.rot.inverse() * (p - g.pos);
            let level: f64 = (0..3).map(|k| (local[k] / g.extents[k]).powi(2)).sum();
            assert!((level - 1.0).abs() < 1e-9, "t {t}: on the surface ({level})");
            assert!((local.x / 0.3 - t).abs() < 1e-9, "t {t}: at that fraction of the main axis");
            let grad = g.rot * Vector3::new(local.x / 0.09, local.y / 0.01, local.z / 0.0025);
            assert!(close(n, grad.normalize()), "t {t}: the normal is the surface's");
        }
    }
}
