//! Structure-aware damage to MJCF text: attribute values swapped for hostile numbers, attributes
//! renamed, numbers scaled (mild damage that keeps most models valid), elements deleted, duplicated, moved, retagged or transplanted from other files, hostile
//! snippets injected, and byte-level damage (truncation, stray markup) for text that no longer
//! parses.

use rand::Rng;
use rand::seq::IndexedRandom;

/// Values that have broken number parsers, arity checks and physics elsewhere.
const VALUES: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-0",
    "-1",
    "",
    "  ",
    "1 2",
    "0 0 0 0",
    "1 2 3 4 5 6 7 8 9 10 11 12 13",
    "1,2,3",
    "0x10",
    "abc",
    "true",
    "free",
    "99999999999999999999999",
    "1e6",
    "-1e6",
    "0 0 0",
    "1 0 0 0",
    "0 0 1 0",
    "-0.1 0 0 0.1 0 0",
    "hinge",
    "mesh",
    "ellipsoid",
    "auto",
    "radian",
    "missing_name",
    "\u{00e9}\u{4e2d}",
    "1e-9",
    "0.5 nan 0.5",
];

/// Attribute names the pipeline reads: renaming to one of them moves a value where it does harm.
const NAMES: &[&str] = &[
    "pos",
    "quat",
    "euler",
    "axisangle",
    "xyaxes",
    "zaxis",
    "size",
    "fromto",
    "type",
    "class",
    "childclass",
    "name",
    "joint",
    "range",
    "gear",
    "ctrlrange",
    "ctrllimited",
    "mass",
    "density",
    "axis",
    "ref",
    "damping",
    "stiffness",
    "armature",
    "limited",
    "mesh",
    "material",
    "tendon",
    "site",
    "body",
    "body1",
    "file",
    "meshdir",
    "angle",
    "coordinate",
    "inertiafromgeom",
    "fluidshape",
    "fluidcoef",
    "timestep",
    "kp",
    "kv",
    "forcerange",
    "contype",
    "conaffinity",
    "group",
    "rgba",
    "scale",
    "target",
    "objtype",
    "objname",
    "springref",
];

/// Tags an element may be turned into.
const TAGS: &[&str] = &[
    "body",
    "geom",
    "joint",
    "site",
    "freejoint",
    "default",
    "include",
    "frame",
    "motor",
    "position",
    "velocity",
    "general",
    "tendon",
    "fixed",
    "spatial",
    "option",
    "compiler",
    "asset",
    "mesh",
    "worldbody",
    "actuator",
    "sensor",
    "replicate",
    "attach",
    "composite",
    "flexcomp",
    "light",
    "camera",
    "inertial",
    "mujoco",
    "equality",
    "contact",
    "exclude",
    "keyframe",
    "key",
    "texture",
    "material",
    "hfield",
    "skin",
    "custom",
];

/// Snippets that reach the odd corners of the reader, the view and the graph.
const SNIPPETS: &[&str] = &[
    r#"<include file="part.xml"/>"#,
    r#"<include file="case.xml"/>"#,
    r#"<include file="../outside.xml"/>"#,
    r#"<include file="/etc/passwd"/>"#,
    r#"<include file="bad.xml"/>"#,
    r#"<include/>"#,
    r#"<body><freejoint/><geom size="nan"/></body>"#,
    r#"<body name="b"><joint name="j" type="hinge"/><geom type="capsule" fromto="0 0 0 0 0 0" size="0.05"/></body>"#,
    r#"<body childclass="nope"><geom size="0.1"/></body>"#,
    r#"<default class="a"><default class="a"/></default>"#,
    r#"<default><default class="x"><geom size="-1"/></default></default>"#,
    r#"<joint type="ball"/>"#,
    r#"<joint type="slide" axis="0 0 0"/>"#,
    r#"<geom type="mesh" mesh="m"/>"#,
    r#"<geom type="box" size="1e300 1e300 1e300"/>"#,
    r#"<geom type="plane" size="0 0 0"/>"#,
    r#"<site name="s"/>"#,
    r#"<frame pos="1 0 0"><body><geom size="0.1"/></body></frame>"#,
    r#"<replicate count="3" offset="0.1 0 0"><body><geom size="0.1"/></body></replicate>"#,
    r#"<attach model="x" body="y" prefix="p"/>"#,
    r#"<composite type="grid" count="3 3 1"/>"#,
    r#"<tendon><fixed name="t"><joint joint="j" coef="1"/></fixed><spatial><site site="s"/></spatial></tendon>"#,
    r#"<actuator><motor joint="j" gear="1e300"/><position joint="missing" kp="nan"/><motor tendon="t"/></actuator>"#,
    r#"<sensor><jointpos joint="j"/><framepos objtype="body" objname="nope"/></sensor>"#,
    r#"<equality><weld body1="a" body2="b"/><connect body1="b" anchor="0 0 0"/></equality>"#,
    r#"<contact><exclude body1="a" body2="a"/><pair geom1="x" geom2="y"/></contact>"#,
    r#"<asset><mesh name="m" file="missing.stl"/><mesh name="v" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/><hfield name="h" nrow="2" ncol="2" size="1 1 1 1"/></asset>"#,
    r#"<compiler angle="degree" coordinate="global" meshdir="../../"/>"#,
    r#"<option timestep="-1" gravity="nan 0 0"/>"#,
    r#"<keyframe><key qpos="1 2 3"/></keyframe>"#,
    r#"<![CDATA[ <body/> ]]>"#,
    "<!-- a comment -- with dashes -->",
    "&amp;&lt;&#0;&#xFFFF;",
];

/// Applies one to three damages to `text`; `others` are texts to transplant elements from.
pub fn damage(text: &str, others: &[String], rng: &mut impl Rng) -> String {
    let mut t = text.to_string();
    for _ in 0..rng.random_range(1..=3) {
        t = once(&t, others, rng);
    }
    t
}

fn once(t: &str, others: &[String], rng: &mut impl Rng) -> String {
    let structural = rng.random_bool(0.9);
    match roxmltree::Document::parse(t) {
        Ok(doc) if structural => structure(&doc, t, others, rng).unwrap_or_else(|| bytes(t, rng)),
        _ => bytes(t, rng),
    }
}

/// Element ranges (below the top-level element) and attribute (name, value) ranges.
struct Spans {
    elements: Vec<(std::ops::Range<usize>, String)>,
    names: Vec<std::ops::Range<usize>>,
    values: Vec<std::ops::Range<usize>>,
}

fn spans(doc: &roxmltree::Document) -> Spans {
    let mut s = Spans { elements: Vec::new(), names: Vec::new(), values: Vec::new() };
    let root = doc.root_element();
    for n in root.descendants().filter(|n| n.is_element()) {
        if n != root {
            s.elements.push((n.range(), n.tag_name().name().to_string()));
        }
        for a in n.attributes() {
            s.names.push(a.range_qname());
            s.values.push(a.range_value());
        }
    }
    s
}

fn splice(t: &str, r: std::ops::Range<usize>, with: &str) -> String {
    format!("{}{}{}", &t[..r.start], with, &t[r.end..])
}

fn structure(doc: &roxmltree::Document, t: &str, others: &[String], rng: &mut impl Rng) -> Option<String> {
    let s = spans(doc);
    Some(match rng.random_range(0..12) {
        // Mild damage keeps most models valid, so that cases reach the operators and MuJoCo.
        9..=11 => {
            let r = s.values.choose(rng)?.clone();
            let scaled = scale_numbers(&t[r.clone()], rng);
            splice(t, r, &scaled)
        }
        0 | 1 => {
            let r = s.values.choose(rng)?.clone();
            let v = if rng.random_bool(0.2) { format!("{:e}", rng.random_range(-1e4..1e4)) } else { pick(VALUES, rng) };
            splice(t, r, &v)
        }
        2 => splice(t, s.names.choose(rng)?.clone(), &pick(NAMES, rng)),
        3 => splice(t, s.elements.choose(rng).cloned()?.0, ""),
        4 => {
            let (r, _) = s.elements.choose(rng).cloned()?;
            let copy = t[r.clone()].to_string();
            splice(t, r.end..r.end, &copy)
        }
        5 => {
            let (from, _) = s.elements.choose(rng).cloned()?;
            let copy = t[from].to_string();
            let at = insertion_point(t, &s, rng)?;
            splice(t, at..at, &copy)
        }
        6 => retag(t, &s.elements.choose(rng).cloned()?, rng),
        7 => {
            let at = insertion_point(t, &s, rng)?;
            let snippet = transplant(others, rng).unwrap_or_else(|| pick(SNIPPETS, rng));
            splice(t, at..at, &snippet)
        }
        _ => {
            let at = insertion_point(t, &s, rng)?;
            splice(t, at..at, &pick(SNIPPETS, rng))
        }
    })
}

/// Each number of a value multiplied by a factor between 0.1 and 10 (or negated, now and then);
/// words are kept.
fn scale_numbers(value: &str, rng: &mut impl Rng) -> String {
    let scale = |w: &str, rng: &mut dyn rand::RngCore| match w.parse::<f64>() {
        Ok(x) => {
            let f = 10f64.powf(rand::Rng::random_range(rng, -1.0..1.0));
            let sign = if rand::Rng::random_bool(rng, 0.1) { -1.0 } else { 1.0 };
            format!("{}", sign * x * f)
        }
        Err(_) => w.to_string(),
    };
    value.split_whitespace().map(|w| scale(w, rng)).collect::<Vec<_>>().join(" ")
}

/// A place just before some element or just before some closing tag.
fn insertion_point(t: &str, s: &Spans, rng: &mut impl Rng) -> Option<usize> {
    let (r, tag) = s.elements.choose(rng)?;
    let close = format!("</{tag}>");
    if rng.random_bool(0.5) && t[r.clone()].ends_with(&close) {
        return Some(r.end - close.len());
    }
    Some(r.start)
}

/// An element of another file, as text.
fn transplant(others: &[String], rng: &mut impl Rng) -> Option<String> {
    let text = others.choose(rng)?;
    let doc = roxmltree::Document::parse(text).ok()?;
    let s = spans(&doc);
    let (r, _) = s.elements.choose(rng)?;
    Some(text[r.clone()].to_string())
}

fn retag(t: &str, (r, tag): &(std::ops::Range<usize>, String), rng: &mut impl Rng) -> String {
    let new = pick(TAGS, rng);
    let inner = &t[r.clone()];
    let close = format!("</{tag}>");
    let body = inner.strip_prefix(&format!("<{tag}")).unwrap_or(inner);
    let renamed = match body.strip_suffix(&close) {
        Some(mid) => format!("<{new}{mid}</{new}>"),
        None => format!("<{new}{body}"),
    };
    splice(t, r.clone(), &renamed)
}

fn bytes(t: &str, rng: &mut impl Rng) -> String {
    if t.is_empty() {
        return pick(SNIPPETS, rng);
    }
    let at = floor_char(t, rng.random_range(0..t.len()));
    match rng.random_range(0..5) {
        0 => t[..at].to_string(),
        1 => {
            let end = floor_char(t, (at + rng.random_range(1..64)).min(t.len()));
            splice(t, at..end, "")
        }
        2 => splice(t, at..at, &pick(&["<", ">", "&", "\"", "'", "\0", "</", "<!--", "]]>", "\u{FFFF}", "<a"], rng)),
        3 => {
            let end = floor_char(t, (at + rng.random_range(1..200)).min(t.len()));
            let copy = t[at..end].to_string();
            splice(t, end..end, &copy)
        }
        _ => splice(t, at..at, &pick(SNIPPETS, rng)),
    }
}

fn floor_char(t: &str, mut i: usize) -> usize {
    while !t.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn pick(list: &[&str], rng: &mut impl Rng) -> String {
    list.choose(rng).copied().unwrap_or("").to_string()
}
