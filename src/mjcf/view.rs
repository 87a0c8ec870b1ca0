//! The computed view of a document: `<compiler>` settings and `<default>` classes resolved, numbers
//! parsed and checked, orientations turned into quaternions. Nothing here writes to the tree: the
//! author's attributes stay as written.

use super::doc::{Document, ElementRef};
use super::error::{MjcfError, Result};
use nalgebra::{Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// The actuator tags of MJCF; they share one default slot, as in MuJoCo.
pub const ACTUATOR_TAGS: &[&str] =
    &["general", "motor", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle", "adhesion", "dcmotor"];

/// `<compiler>` settings that change how attributes are read.
#[derive(Debug, Clone)]
pub struct Compiler {
    /// `angle="degree"` (MJCF's default) rather than radians.
    pub degrees: bool,
    /// `eulerseq`, e.g. `xyz` (lower case: rotating axes; upper case: fixed axes).
    pub eulerseq: [u8; 3],
    /// `autolimits` (default true): a `range` alone enables limits.
    pub autolimits: bool,
}

impl Default for Compiler {
    fn default() -> Self {
        Compiler { degrees: true, eulerseq: *b"xyz", autolimits: true }
    }
}

impl Compiler {
    /// Reads the settings from the first `<compiler>` element, refusing what MuJoCo 3 refuses.
    pub fn from_doc(doc: &Document) -> Result<Compiler> {
        let mut c = Compiler::default();
        for e in doc.sections("compiler") {
            c.read(e)?;
        }
        Ok(c)
    }

    fn read(&mut self, e: ElementRef) -> Result<()> {
        if let Some(a) = e.attr("angle") {
            self.degrees = match a {
                "degree" => true,
                "radian" => false,
                _ => return Err(bad(e, "angle", a, "expected degree or radian")),
            };
        }
        if let Some(s) = e.attr("eulerseq") {
            let ok = s.len() == 3 && s.bytes().all(|b| b"xyzXYZ".contains(&b));
            if !ok {
                return Err(bad(e, "eulerseq", s, "expected three of x, y, z, X, Y, Z"));
            }
            self.eulerseq.copy_from_slice(s.as_bytes());
        }
        if let Some(s) = e.attr("autolimits") {
            self.autolimits = s == "true";
        }
        if let Some(s) = e.attr("coordinate").filter(|s| *s != "local") {
            return Err(MjcfError::Unsupported {
                pos: e.at(),
                feature: format!("coordinate=\"{s}\""),
                hint: "MuJoCo 3 supports local coordinates only; convert the model".into(),
            });
        }
        Ok(())
    }

    /// An angle as written, in radians.
    pub fn angle(&self, v: f64) -> f64 {
        if self.degrees { v.to_radians() } else { v }
    }
}

/// One `<default>` class: its parent and the attributes it sets, per element tag.
#[derive(Debug, Clone, Default)]
struct Class {
    parent: Option<String>,
    attrs: HashMap<String, Vec<(String, String)>>,
}

/// All default classes of a document.
#[derive(Debug, Clone, Default)]
pub struct Defaults {
    classes: HashMap<String, Class>,
}

fn slot(tag: &str) -> &str {
    if ACTUATOR_TAGS.contains(&tag) { "actuator" } else { tag }
}

impl Defaults {
    /// Collects the `<default>` tree (the top-level one is class `main`).
    pub fn from_doc(doc: &Document) -> Result<Defaults> {
        let mut d = Defaults::default();
        d.classes.insert("main".into(), Class::default());
        for e in doc.sections("default") {
            let name = e.attr("class").unwrap_or("main").to_string();
            d.add_class(e, name, None)?;
        }
        Ok(d)
    }

    fn add_class(&mut self, e: ElementRef, name: String, parent: Option<String>) -> Result<()> {
        // Top-level `<default>` sections all add to `main`; any other class is defined once (as
        // MuJoCo requires: a repeated name would make a class its own parent).
        if parent.is_some() && self.classes.contains_key(&name) {
            return Err(MjcfError::Invalid { pos: e.at(), message: format!("repeated default class name '{name}'") });
        }
        let mut class = self.classes.remove(&name).unwrap_or_default();
        class.parent = parent;
        for c in e.elements().into_iter().filter(|c| c.tag() != "default") {
            let slot = class.attrs.entry(slot(c.tag()).to_string()).or_default();
            for (k, v) in c.attrs() {
                match slot.iter_mut().find(|(kk, _)| kk == k) {
                    Some(s) => s.1 = v.clone(),
                    None => slot.push((k.clone(), v.clone())),
                }
            }
        }
        self.classes.insert(name.clone(), class);
        for c in e.elements().into_iter().filter(|c| c.tag() == "default") {
            let Some(child) = c.attr("class") else {
                return Err(MjcfError::Invalid { pos: c.at(), message: "a nested <default> needs a class".into() });
            };
            self.add_class(c, child.to_string(), Some(name.clone()))?;
        }
        Ok(())
    }

    /// Whether a class exists.
    pub fn has(&self, class: &str) -> bool {
        self.classes.contains_key(class)
    }

    /// The attributes a class (or its ancestors) gives elements with this tag, by name.
    pub fn set_for(&self, class: &str, tag: &str) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        let mut cur = Some(class);
        while let Some(name) = cur {
            let Some(c) = self.classes.get(name) else { break };
            for (k, _) in c.attrs.get(slot(tag)).into_iter().flatten() {
                if !out.contains(&k.as_str()) {
                    out.push(k);
                }
            }
            cur = c.parent.as_deref().or(if name == "main" { None } else { Some("main") });
        }
        out
    }

    /// The value a class (or its ancestors) gives an attribute of elements with this tag.
    pub fn lookup(&self, class: &str, tag: &str, attr: &str) -> Option<&str> {
        let mut cur = Some(class);
        while let Some(name) = cur {
            let c = self.classes.get(name)?;
            let hit = c.attrs.get(slot(tag)).and_then(|v| v.iter().find(|(k, _)| k == attr));
            if let Some((_, v)) = hit {
                return Some(v);
            }
            cur = c.parent.as_deref().or(if name == "main" { None } else { Some("main") });
        }
        None
    }
}

/// The resolved view of a document: compiler settings and defaults.
#[derive(Debug, Clone)]
pub struct View {
    /// `<compiler>` settings.
    pub compiler: Compiler,
    /// `<default>` classes.
    pub defaults: Defaults,
}

impl View {
    /// Builds the view and checks every numeric attribute of the document.
    pub fn new(doc: &Document) -> Result<View> {
        super::validate::check_numbers(doc.root())?;
        Ok(View { compiler: Compiler::from_doc(doc)?, defaults: Defaults::from_doc(doc)? })
    }

    /// The default class that applies to an element (checked to exist).
    pub fn class_of<'a>(&self, e: ElementRef<'a>) -> Result<&'a str> {
        let class = e.class();
        if !self.defaults.has(class) {
            return Err(MjcfError::Invalid { pos: e.at(), message: format!("unknown default class '{class}'") });
        }
        Ok(class)
    }

    /// An attribute: as written, else from the element's default class.
    pub fn get<'a>(&'a self, e: ElementRef<'a>, attr: &str) -> Option<&'a str> {
        if let Some(v) = e.attr(attr) {
            return Some(v);
        }
        let class = self.class_of(e).ok()?;
        self.defaults.lookup(class, e.tag(), attr)
    }

    /// A numeric attribute (resolved), parsed.
    pub fn nums(&self, e: ElementRef, attr: &str) -> Result<Option<Vec<f64>>> {
        match self.get(e, attr) {
            Some(v) => parse_nums(v).map(Some).map_err(|m| bad(e, attr, v, &m)),
            None => Ok(None),
        }
    }

    /// The first number of a numeric attribute (resolved), if any.
    pub fn first(&self, e: ElementRef, attr: &str) -> Result<Option<f64>> {
        Ok(self.nums(e, attr)?.and_then(|v| v.first().copied()))
    }

    /// A numeric attribute with exactly `N` numbers, or `default`.
    pub fn vec<const N: usize>(&self, e: ElementRef, attr: &str, default: [f64; N]) -> Result<[f64; N]> {
        let Some(v) = self.nums(e, attr)? else { return Ok(default) };
        if v.len() < N {
            let raw = self.get(e, attr).unwrap_or("");
            return Err(bad(e, attr, raw, &format!("expected {N} numbers")));
        }
        let mut out = default;
        out.copy_from_slice(&v[..N]);
        Ok(out)
    }

    /// An element's `pos` (resolved through its defaults; zero when absent).
    pub fn pos(&self, e: ElementRef) -> Result<Vector3<f64>> {
        Ok(Vector3::from(self.vec(e, "pos", [0.0; 3])?))
    }

    /// The orientation an element's attributes give (quat, axisangle, euler, xyaxes, zaxis).
    pub fn orientation(&self, e: ElementRef) -> Result<UnitQuaternion<f64>> {
        if let Some(q) = self.nums(e, "quat")? {
            return quat_from(e, &q);
        }
        if let Some(v) = self.nums(e, "axisangle")? {
            let axis = unit(e, "axisangle", &v)?;
            return Ok(UnitQuaternion::from_axis_angle(&axis, self.compiler.angle(*v.get(3).unwrap_or(&0.0))));
        }
        if let Some(v) = self.nums(e, "euler")? {
            return Ok(self.euler(&v));
        }
        if let Some(v) = self.nums(e, "xyaxes")? {
            return xyaxes(e, &v);
        }
        if let Some(v) = self.nums(e, "zaxis")? {
            let z = unit(e, "zaxis", &v)?;
            return Ok(UnitQuaternion::rotation_between(&Vector3::z(), &z)
                .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)));
        }
        Ok(UnitQuaternion::identity())
    }

    fn euler(&self, v: &[f64]) -> UnitQuaternion<f64> {
        let mut q = UnitQuaternion::identity();
        for (i, &c) in self.compiler.eulerseq.iter().enumerate() {
            let axis = match c.to_ascii_lowercase() {
                b'x' => Vector3::x_axis(),
                b'y' => Vector3::y_axis(),
                _ => Vector3::z_axis(),
            };
            let r = UnitQuaternion::from_axis_angle(&axis, self.compiler.angle(*v.get(i).unwrap_or(&0.0)));
            q = if c.is_ascii_lowercase() { q * r } else { r * q };
        }
        q
    }
}

fn quat_from(e: ElementRef, q: &[f64]) -> Result<UnitQuaternion<f64>> {
    if q.len() < 4 || q.iter().take(4).map(|x| x * x).sum::<f64>() < 1e-20 {
        return Err(bad(e, "quat", e.attr("quat").unwrap_or(""), "expected 4 numbers, not all zero"));
    }
    let quat = nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
    Ok(UnitQuaternion::from_quaternion(quat))
}

fn unit(e: ElementRef, attr: &str, v: &[f64]) -> Result<Unit<Vector3<f64>>> {
    let raw = e.attr(attr).unwrap_or("");
    if v.len() < 3 {
        return Err(bad(e, attr, raw, "expected at least 3 numbers"));
    }
    Unit::try_new(Vector3::new(v[0], v[1], v[2]), 1e-12).ok_or_else(|| bad(e, attr, raw, "axis has zero length"))
}

fn xyaxes(e: ElementRef, v: &[f64]) -> Result<UnitQuaternion<f64>> {
    let raw = e.attr("xyaxes").unwrap_or("");
    if v.len() < 6 {
        return Err(bad(e, "xyaxes", raw, "expected 6 numbers"));
    }
    let x = Vector3::new(v[0], v[1], v[2]);
    let y0 = Vector3::new(v[3], v[4], v[5]);
    let x = x.try_normalize(1e-12).ok_or_else(|| bad(e, "xyaxes", raw, "x axis has zero length"))?;
    let y = (y0 - x * x.dot(&y0)).try_normalize(1e-12).ok_or_else(|| bad(e, "xyaxes", raw, "axes are parallel"))?;
    let z = x.cross(&y);
    let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
    Ok(UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m)))
}

/// Parses a whitespace-separated list of finite numbers.
pub fn parse_nums(s: &str) -> std::result::Result<Vec<f64>, String> {
    s.split_whitespace()
        .map(|t| match t.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            Ok(_) => Err(format!("'{t}' is not a finite number")),
            Err(_) => Err(format!("'{t}' is not a number")),
        })
        .collect()
}

/// An attribute error at an element.
pub fn bad(e: ElementRef, attr: &str, value: &str, message: &str) -> MjcfError {
    MjcfError::BadAttribute {
        pos: e.at(),
        tag: e.tag().to_string(),
        attr: attr.to_string(),
        value: value.to_string(),
        message: message.to_string(),
    }
}

/// Formats a number compactly for writing back into an attribute.
pub fn fmt_num(x: f64) -> String {
    if x.abs() < 1e-12 {
        return "0".to_string();
    }
    if x.abs() < 1e-3 {
        let s = format!("{x:.8e}");
        let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let mant = mant.trim_end_matches('0').trim_end_matches('.');
        return format!("{mant}e{exp}");
    }
    let s = format!("{x:.9}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Formats numbers as an MJCF list.
pub fn fmt_nums(v: &[f64]) -> String {
    v.iter().map(|&x| fmt_num(x)).collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_format_compactly_and_round_trip() {
        assert_eq!(fmt_num(0.0), "0");
        assert_eq!(fmt_num(-1e-15), "0");
        assert_eq!(fmt_num(0.1 + 0.2), "0.3");
        assert_eq!(fmt_num(-2.5), "-2.5");
        assert_eq!(fmt_num(5e-4), "5e-4");
        for x in [1.234567891, -0.000123456, 42.0, 0.012] {
            let back: f64 = fmt_num(x).parse().unwrap();
            assert!((back - x).abs() <= 1e-9 * x.abs().max(1.0), "{x} -> {}", fmt_num(x));
        }
        assert_eq!(parse_nums(" 1  2\n3 ").unwrap(), vec![1.0, 2.0, 3.0]);
        assert!(parse_nums("1 nan").is_err() && parse_nums("1 x").is_err());
    }

    /// The orientation of a geom with `attrs`, in a model with `compiler`.
    fn turn(compiler: &str, attrs: &str) -> UnitQuaternion<f64> {
        let text = format!("<mujoco>{compiler}<worldbody><geom {attrs}/></worldbody></mujoco>");
        let doc = Document::parse_str(&text, "v.xml").unwrap();
        let geom = doc.root().descendants().into_iter().find(|e| e.tag() == "geom").unwrap();
        View::new(&doc).unwrap().orientation(geom).unwrap()
    }

    #[test]
    fn euler_sequences_follow_mujoco_intrinsic_and_extrinsic_rules() {
        let intrinsic = turn("", r#"euler="90 90 0""#);
        let extrinsic = turn(r#"<compiler eulerseq="XYZ"/>"#, r#"euler="90 90 0""#);
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let ry = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        assert!(intrinsic.angle_to(&(rx * ry)) < 1e-9);
        assert!(extrinsic.angle_to(&(ry * rx)) < 1e-9);
        let q = turn(r#"<compiler angle="radian"/>"#, r#"axisangle="0 0 1 3.14159265358979""#);
        assert!((q * Vector3::x() + Vector3::x()).norm() < 1e-9);
    }

    #[test]
    fn xyaxes_and_zaxis_give_the_frames_they_name() {
        let q = turn("", r#"xyaxes="0 1 0 -1 0 0""#);
        assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-9);
        let z = turn("", r#"zaxis="1 0 0""#);
        assert!((z * Vector3::z() - Vector3::x()).norm() < 1e-9);
        let flip = turn("", r#"zaxis="0 0 -1""#);
        assert!((flip * Vector3::z() + Vector3::z()).norm() < 1e-9);
    }

    #[test]
    fn nested_default_classes_inherit_from_their_parents() {
        let doc = Document::parse_str(
            r#"<mujoco><default><joint damping="1"/><default class="a"><joint stiffness="2"/>
               <default class="b"><joint damping="3"/></default></default></default><worldbody/></mujoco>"#,
            "d.xml",
        )
        .unwrap();
        let d = Defaults::from_doc(&doc).unwrap();
        assert_eq!(d.lookup("b", "joint", "damping"), Some("3"));
        assert_eq!(d.lookup("b", "joint", "stiffness"), Some("2"));
        assert_eq!(d.lookup("a", "joint", "damping"), Some("1"));
        assert_eq!(d.lookup("main", "joint", "stiffness"), None);
        assert!(!d.has("c"));
    }
}
