//! Parameter metadata for ground stations, generated from the one table in
//! ArduPilot's two formats:
//!
//! * JSON (`apm.pdef.json`): `{"json": {"version": 0}, GROUP: {NAME: {...}}}`
//!   with `DisplayName`, `Description`, `User`, `Units`,
//!   `Range: {"low", "high"}` (as strings), and `"True"` for `ReadOnly` and
//!   `RebootRequired`; groups are the name prefixes (`VEL_`, `SIM_` …).
//! * XML (`apm.pdef.xml`), which MAVProxy reads (`param set_xml_filepath
//!   FILE`, then `param help NAME`) and QGroundControl's ArduPilot support
//!   is built on: vehicle parameters under `<vehicles>` named `Rover:NAME`,
//!   the simulator's under `<libraries>` (MAVProxy needs both sections).

use super::file::format_value;
use super::table::{ParamDef, TABLE};
use serde_json::{json, Map, Value};
use std::fmt::Write as _;

/// The vehicle name ground stations know trikepilot's parameters under.
pub const VEHICLE: &str = "Rover";

/// The prefix that groups parameters (`VEL_KP` → `VEL_`).
fn group(name: &str) -> String {
    match name.find('_') {
        Some(i) => name[..=i].to_string(),
        None => String::new(),
    }
}

/// A short human name: the description up to its first parenthesis.
fn display_name(def: &ParamDef) -> &'static str {
    let d = def.description;
    d.split(" (").next().unwrap_or(d).trim()
}

fn user(def: &ParamDef) -> &'static str {
    if def.read_only || def.reboot_required || def.name.starts_with("SIM_") {
        "Advanced"
    } else {
        "Standard"
    }
}

fn is_library(def: &ParamDef) -> bool {
    def.name.starts_with("SIM_")
}

/// The JSON metadata (`apm.pdef.json` layout), pretty-printed with sorted keys.
pub fn render_json() -> String {
    let mut root = Map::new();
    root.insert("json".into(), json!({ "version": 0 }));
    for def in TABLE {
        let mut p = Map::new();
        p.insert("DisplayName".into(), display_name(def).into());
        p.insert("Description".into(), def.description.into());
        p.insert("User".into(), user(def).into());
        p.insert(
            "Range".into(),
            json!({
                "low": format_value(def.kind, def.min),
                "high": format_value(def.kind, def.max),
            }),
        );
        if !def.units.is_empty() {
            p.insert("Units".into(), def.units.into());
        }
        if def.read_only {
            p.insert("ReadOnly".into(), "True".into());
        }
        if def.reboot_required {
            p.insert("RebootRequired".into(), "True".into());
        }
        let g = root
            .entry(group(def.name))
            .or_insert_with(|| Value::Object(Map::new()));
        if let Value::Object(m) = g {
            m.insert(def.name.into(), Value::Object(p));
        }
    }
    // serde_json's Map is ordered by key (no `preserve_order`): sorted output.
    let mut text = serde_json::to_string_pretty(&Value::Object(root)).unwrap_or_default();
    text.push('\n');
    text
}

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

fn xml_param(out: &mut String, def: &ParamDef, name: &str) {
    let _ = writeln!(
        out,
        "<param humanName=\"{}\" name=\"{}\" documentation=\"{}\" user=\"{}\">",
        xml_escape(display_name(def)),
        xml_escape(name),
        xml_escape(def.description),
        user(def)
    );
    let _ = writeln!(
        out,
        "<field name=\"Range\">{} {}</field>",
        format_value(def.kind, def.min),
        format_value(def.kind, def.max)
    );
    if !def.units.is_empty() {
        let _ = writeln!(
            out,
            "<field name=\"Units\">{}</field>",
            xml_escape(def.units)
        );
    }
    if def.read_only {
        out.push_str("<field name=\"ReadOnly\">True</field>\n");
    }
    if def.reboot_required {
        out.push_str("<field name=\"RebootRequired\">True</field>\n");
    }
    out.push_str("</param>\n");
}

/// The XML metadata (`apm.pdef.xml` layout).
pub fn render_xml() -> String {
    let mut out = String::from(
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n\
         <!-- trikepilot parameters, generated from the parameter table by `trikepilot params metadata` (XML format); a test checks it matches the code -->\n\
         <paramfile>\n<vehicles>\n",
    );
    let _ = writeln!(out, "<parameters name=\"{VEHICLE}\">");
    for def in TABLE.iter().filter(|d| !is_library(d)) {
        xml_param(&mut out, def, &format!("{VEHICLE}:{}", def.name));
    }
    out.push_str("</parameters>\n</vehicles>\n<libraries>\n");
    out.push_str("<parameters name=\"SIM_\">\n");
    for def in TABLE.iter().filter(|d| is_library(d)) {
        xml_param(&mut out, def, def.name);
    }
    out.push_str("</parameters>\n</libraries>\n</paramfile>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_has_every_parameter_once_with_its_range() {
        let v: Value = serde_json::from_str(&render_json()).unwrap();
        assert_eq!(v["json"]["version"], 0);
        let mut n = 0;
        for (k, g) in v.as_object().unwrap() {
            if k == "json" {
                continue;
            }
            n += g.as_object().unwrap().len();
        }
        assert_eq!(n, TABLE.len());
        let p = &v["CRUISE_"]["CRUISE_SPEED"];
        assert_eq!(p["Units"], "m/s");
        assert_eq!(p["Range"]["low"], "0");
        assert_eq!(p["Range"]["high"], "10");
        assert_eq!(v["SIM_"]["SIM_SEED"]["RebootRequired"], "True");
        assert_eq!(v["FORMAT_"]["FORMAT_VERSION"]["ReadOnly"], "True");
    }

    #[test]
    fn xml_names_vehicle_parameters_like_ardupilot() {
        let x = render_xml();
        assert!(x.contains("name=\"Rover:CRUISE_SPEED\""));
        assert!(x.contains("<parameters name=\"SIM_\">\n<param "));
        assert_eq!(x.matches("<param ").count(), TABLE.len());
        assert!(!x.contains(" & "));
        // XML forbids "--" inside a comment.
        for c in x.split("<!--").skip(1) {
            let body = c.split("-->").next().unwrap_or("");
            assert!(!body.contains("--"), "{body}");
        }
    }
}
