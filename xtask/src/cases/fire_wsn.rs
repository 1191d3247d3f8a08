//! fire-wsn case kinds.
use fire_wsn::detect::Method;
use fire_wsn::frame::{Decoder, Frame};
use fire_wsn::sim::ScenarioKind;
use fire_wsn::sim::{virtual_run, virtual_world};
use serde_json::{Value, json};

/// Frames (JSON) to their bytes (hex), checked to decode back to themselves: the wire format
/// recorded, so a change to it shows here.
pub fn frames(input: &Value) -> Result<Value, String> {
    let frames: Vec<Frame> =
        serde_json::from_value(input["frames"].clone()).map_err(|e| e.to_string())?;
    let mut hex = Vec::new();
    for f in &frames {
        let b = f.encode();
        let back: Vec<_> = Decoder::new().feed(&b).collect();
        if back != vec![Ok(f.clone())] {
            return Err(format!("{f:?} decodes to {back:?}"));
        }
        hex.push(
            b.iter()
                .map(|x| format!("{x:02X}"))
                .collect::<Vec<_>>()
                .join(" "),
        );
    }
    Ok(json!({ "hex": hex }))
}

/// A scenario on the default building in virtual time (2 s polls): every event raised.
pub fn scenario(input: &Value) -> Result<Value, String> {
    let kind: ScenarioKind = input["scenario"]
        .as_str()
        .ok_or("scenario: a name")?
        .parse()
        .map_err(|e: fire_wsn::Error| e.to_string())?;
    let seed = input["seed"].as_u64().unwrap_or(7);
    let (mut c, mut e) =
        virtual_world(kind, None, seed, Method::default()).map_err(|e| e.to_string())?;
    let to = input["duration_s"].as_f64().unwrap_or(600.0);
    let ev = virtual_run(&mut c, &mut e, 0.0, to, 2.0);
    Ok(json!({
        "events": ev.iter().map(|x| json!({
            "kind": x.kind.name(),
            "node": x.node,
            "raised_at": x.raised_at,
            "recommendation": x.recommendation,
        })).collect::<Vec<_>>(),
        "radio": c.stats(),
    }))
}
