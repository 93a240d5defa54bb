//! The XML stream description in the IOHeader: parsing what DV, dv-processing and faery write, and
//! writing ours.
//!
//! DV's layout: `<dv version="2.0"><node name="outInfo" path="…/outInfo/">`, then one `<node
//! name="ID">` per stream (ID = the stream id in packet headers) with `<attr key="…" type="…">`
//! children `compression`, `originalModuleName`, `originalOutputName`, `typeDescription`,
//! `typeIdentifier` (`EVTS`, `FRME`, `IMUS`, `TRIG`, …), and an `info` node with `sizeX`, `sizeY`
//! (int), `source` (camera name) and `tsOffset` (long).
//!
//! What we add, all of it ignored by readers that look attributes up by key (checked with
//! dv-processing and faery): in the event stream's `info` node a `colorFilter` string attribute with
//! the CFA tile (e.g. `RG/GB`, rows separated by `/`, origin top-left), and a child node `chromadvs`
//! with `sensorName`, `thetaOn`, `thetaOff` (log units, as decimal text), `tool` and `params` (a JSON
//! array of `[key, value]` pairs). Every attribute we add is of type `string`: faery 0.7 rejects a
//! description with any attribute type other than `string`, `int` and `long`.

use crate::formats::StreamInfo;

/// One stream as the description declares it.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct StreamDesc {
    /// Stream id (the `name` of its node).
    pub id: i32,
    /// `typeIdentifier`, e.g. `EVTS`.
    pub type_id: String,
    /// `originalModuleName`.
    pub module: String,
    /// `info/sizeX`, `info/sizeY`, pixels.
    pub size: Option<(usize, usize)>,
    /// `info/source`: the camera name.
    pub source: Option<String>,
    /// `info/colorFilter`: our CFA tile.
    pub color_filter: Option<String>,
    /// `info/chromadvs`: our metadata.
    pub ours: Option<OurMeta>,
}

/// The metadata our writer records in `info/chromadvs`.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct OurMeta {
    /// Sensor name (exact; `source` may hold a fallback).
    pub sensor_name: Option<String>,
    /// ON threshold, log units.
    pub theta_on: Option<f64>,
    /// OFF threshold, log units.
    pub theta_off: Option<f64>,
    /// Program that wrote the file.
    pub tool: Option<String>,
    /// Other parameters, in order.
    pub params: Vec<(String, String)>,
}

/// Largest number of streams accepted (DV files have a handful).
const MAX_STREAMS: usize = 1024;

/// Parses the description. Errors are plain text; the caller names the file and offset.
pub(crate) fn parse(xml: &str) -> Result<Vec<StreamDesc>, String> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| format!("the stream description is not valid XML ({e})"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "dv" {
        return Err(format!(
            "the stream description's root element is <{}>, expected <dv>",
            root.tag_name().name()
        ));
    }
    let out_info = child_node(root, "outInfo").ok_or("the stream description has no outInfo node")?;
    let mut streams = Vec::new();
    for node in out_info.children().filter(|n| n.has_tag_name("node")) {
        let name = node.attribute("name").unwrap_or("");
        let id: i32 = name
            .parse()
            .map_err(|_| format!("stream node name '{name}' is not a stream id"))?;
        if streams.iter().any(|s: &StreamDesc| s.id == id) {
            return Err(format!("stream {id} is declared twice"));
        }
        if streams.len() == MAX_STREAMS {
            return Err(format!("more than {MAX_STREAMS} streams"));
        }
        let mut s = StreamDesc {
            id,
            type_id: attr(node, "typeIdentifier").unwrap_or_default().to_string(),
            module: attr(node, "originalModuleName").unwrap_or_default().to_string(),
            ..StreamDesc::default()
        };
        if let Some(info) = child_node(node, "info") {
            let dim = |k: &str| -> Result<Option<usize>, String> {
                match attr(info, k) {
                    None => Ok(None),
                    Some(v) => v
                        .trim()
                        .parse::<usize>()
                        .map(Some)
                        .map_err(|_| format!("stream {id}: {k} '{v}' is not a size")),
                }
            };
            if let (Some(w), Some(h)) = (dim("sizeX")?, dim("sizeY")?) {
                s.size = Some((w, h));
            }
            s.source = attr(info, "source").map(str::to_string);
            s.color_filter = attr(info, "colorFilter").map(str::to_string);
            if let Some(n) = child_node(info, "chromadvs") {
                s.ours = Some(parse_ours(n, id)?);
            }
        }
        streams.push(s);
    }
    Ok(streams)
}

fn parse_ours(n: roxmltree::Node<'_, '_>, id: i32) -> Result<OurMeta, String> {
    let num = |k: &str| -> Result<Option<f64>, String> {
        attr(n, k)
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("stream {id}: {k} '{v}' is not a number"))
            })
            .transpose()
    };
    let params = match attr(n, "params") {
        None => Vec::new(),
        Some(v) => serde_json::from_str::<Vec<(String, String)>>(v)
            .map_err(|e| format!("stream {id}: params is not a JSON list of [key, value] pairs ({e})"))?,
    };
    Ok(OurMeta {
        sensor_name: attr(n, "sensorName").map(str::to_string),
        theta_on: num("thetaOn")?,
        theta_off: num("thetaOff")?,
        tool: attr(n, "tool").map(str::to_string),
        params,
    })
}

/// The child `<node name="NAME">` of `n`.
fn child_node<'a, 'i>(n: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children()
        .find(|c| c.has_tag_name("node") && c.attribute("name") == Some(name))
}

/// The text of the child `<attr key="KEY">` of `n` (empty text for an empty element).
fn attr<'a>(n: roxmltree::Node<'a, '_>, key: &str) -> Option<&'a str> {
    n.children()
        .find(|c| c.has_tag_name("attr") && c.attribute("key") == Some(key))
        .map(|c| c.text().unwrap_or(""))
}

/// A stream our writer declares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Declared {
    /// Polarity events, stream 0.
    Events,
    /// 8-bit frames, stream 1.
    Frames,
    /// IMU samples, stream 2.
    Imu,
    /// Triggers, stream 3.
    Triggers,
}

impl Declared {
    /// Stream id in packet headers.
    pub fn id(self) -> i32 {
        match self {
            Declared::Events => 0,
            Declared::Frames => 1,
            Declared::Imu => 2,
            Declared::Triggers => 3,
        }
    }
}

/// Escapes text for XML content and attribute values.
fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            // XML 1.0 cannot hold most control characters even escaped: drop them.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => {}
            c => o.push(c),
        }
    }
    o
}

/// The description our writer puts in the IOHeader: the streams in `streams`, for a sensor `info`,
/// compression named `compression` (DV's name, e.g. `LZ4`). Layout and attribute order follow
/// dv-processing's `MonoCameraWriter`.
pub(crate) fn write(streams: &[Declared], info: &StreamInfo, compression: &str) -> String {
    let source = if info.sensor_name.is_empty() {
        "chromadvs".to_string()
    } else {
        info.sensor_name.clone()
    };
    let mut x = String::from("<dv version=\"2.0\">\n    <node name=\"outInfo\" path=\"/outInfo/\">\n");
    for s in streams {
        let id = s.id();
        let (output, ident, description) = match s {
            Declared::Events => ("events", "EVTS", "Array of events (polarity ON/OFF)."),
            Declared::Frames => ("frames", "FRME", "Standard frame (8-bit image)."),
            Declared::Imu => ("imu", "IMUS", "Inertial Measurement Unit data samples."),
            Declared::Triggers => ("triggers", "TRIG", "External triggers and special signals."),
        };
        let a = |key: &str, ty: &str, v: &str| {
            format!("            <attr key=\"{key}\" type=\"{ty}\">{}</attr>\n", escape(v))
        };
        x.push_str(&format!("        <node name=\"{id}\" path=\"/outInfo/{id}/\">\n"));
        x.push_str(&a("compression", "string", compression));
        x.push_str(&a("originalModuleName", "string", "chromadvs"));
        x.push_str(&a("originalOutputName", "string", output));
        x.push_str(&a("typeDescription", "string", description));
        x.push_str(&a("typeIdentifier", "string", ident));
        x.push_str(&format!(
            "            <node name=\"info\" path=\"/outInfo/{id}/info/\">\n"
        ));
        let ia = |key: &str, ty: &str, v: &str| format!("    {}", a(key, ty, v));
        if matches!(s, Declared::Events | Declared::Frames) {
            x.push_str(&ia("sizeX", "int", &info.width.to_string()));
            x.push_str(&ia("sizeY", "int", &info.height.to_string()));
        }
        x.push_str(&ia("source", "string", &source));
        if *s == Declared::Events {
            x.push_str(&ia("colorFilter", "string", &info.cfa.to_string()));
            let params = serde_json::to_string(&info.params).expect("strings serialize");
            x.push_str(&format!(
                "                <node name=\"chromadvs\" path=\"/outInfo/{id}/info/chromadvs/\">\n"
            ));
            let oa = |key: &str, ty: &str, v: &str| format!("        {}", a(key, ty, v));
            x.push_str(&oa("sensorName", "string", &info.sensor_name));
            // Strings, not DV's "double": faery accepts only string, int and long attributes.
            x.push_str(&oa("thetaOn", "string", &info.theta_on.to_string()));
            x.push_str(&oa("thetaOff", "string", &info.theta_off.to_string()));
            x.push_str(&oa("tool", "string", &info.tool));
            x.push_str(&oa("params", "string", &params));
            x.push_str("                </node>\n");
        }
        x.push_str("            </node>\n        </node>\n");
    }
    x.push_str("    </node>\n</dv>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::Cfa;

    /// The description of the DV-written sample recording (tonic's sample.aedat4), abridged to the
    /// event stream and one IMU stream.
    const DV_SAMPLE: &str = r#"<dv version="2.0">
    <node name="outInfo" path="/mainloop/Recorder/outInfo/">
        <node name="0" path="/mainloop/Recorder/outInfo/0/">
            <attr key="compression" type="string">LZ4</attr>
            <attr key="originalModuleName" type="string">capture</attr>
            <attr key="originalOutputName" type="string">events</attr>
            <attr key="typeDescription" type="string">Array of events (polarity ON/OFF).</attr>
            <attr key="typeIdentifier" type="string">EVTS</attr>
            <node name="info" path="/mainloop/Recorder/outInfo/0/info/">
                <attr key="sizeX" type="int">320</attr>
                <attr key="sizeY" type="int">240</attr>
                <attr key="source" type="string">DVXplorer_DXB00010</attr>
                <attr key="tsOffset" type="long">1605507430438338</attr>
            </node>
        </node>
        <node name="2" path="/mainloop/Recorder/outInfo/2/">
            <attr key="typeIdentifier" type="string">IMUS</attr>
            <node name="info" path="/mainloop/Recorder/outInfo/2/info/">
                <attr key="source" type="string">DVXplorer_DXB00010</attr>
            </node>
        </node>
    </node>
</dv>
"#;

    #[test]
    fn parses_dv_description() {
        let s = parse(DV_SAMPLE).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].id, 0);
        assert_eq!(s[0].type_id, "EVTS");
        assert_eq!(s[0].module, "capture");
        assert_eq!(s[0].size, Some((320, 240)));
        assert_eq!(s[0].source.as_deref(), Some("DVXplorer_DXB00010"));
        assert_eq!(s[0].color_filter, None);
        assert_eq!(s[0].ours, None);
        assert_eq!((s[1].id, s[1].type_id.as_str(), s[1].size), (2, "IMUS", None));
    }

    #[test]
    fn our_description_round_trips() {
        let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
        info.sensor_name = "DAVIS346 <colour> & \"friends\"".into();
        info.theta_on = 0.2;
        info.theta_off = 1e-7;
        info.params = vec![("fps".into(), "240".into()), ("a&b".into(), "<x>".into())];
        let x = write(&[Declared::Events, Declared::Frames], &info, "LZ4");
        let s = parse(&x).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].id, s[0].type_id.as_str()), (0, "EVTS"));
        assert_eq!((s[1].id, s[1].type_id.as_str()), (1, "FRME"));
        assert_eq!(s[0].size, Some((346, 260)));
        assert_eq!(s[1].size, Some((346, 260)));
        assert_eq!(s[0].color_filter.as_deref(), Some("RG/GB"));
        let o = s[0].ours.clone().unwrap();
        assert_eq!(o.sensor_name.as_deref(), Some(info.sensor_name.as_str()));
        assert_eq!((o.theta_on, o.theta_off), (Some(0.2), Some(1e-7)));
        assert_eq!(o.tool.as_deref(), Some(info.tool.as_str()));
        assert_eq!(o.params, info.params);
        assert_eq!(s[0].source.as_deref(), Some(info.sensor_name.as_str()));
        assert!(x.contains("<attr key=\"compression\" type=\"string\">LZ4</attr>"));
        assert!(x.contains("<attr key=\"typeIdentifier\" type=\"string\">EVTS</attr>"));
    }

    #[test]
    fn only_attribute_types_faery_accepts() {
        let x = write(&[Declared::Events, Declared::Frames], &StreamInfo::mono(2, 2), "NONE");
        let doc = roxmltree::Document::parse(&x).unwrap();
        for n in doc.descendants().filter(|n| n.has_tag_name("attr")) {
            assert!(
                matches!(n.attribute("type"), Some("string" | "int")),
                "{:?}",
                n.attribute("key")
            );
        }
    }

    #[test]
    fn bad_descriptions_are_errors() {
        for bad in [
            "not xml",
            "<other/>",
            "<dv version=\"2.0\"/>",
            "<dv><node name=\"outInfo\"><node name=\"x\"/></node></dv>",
            "<dv><node name=\"outInfo\"><node name=\"0\"/><node name=\"0\"/></node></dv>",
            "<dv><node name=\"outInfo\"><node name=\"0\"><node name=\"info\"><attr key=\"sizeX\">-3</attr>\
             <attr key=\"sizeY\">2</attr></node></node></node></dv>",
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }
}
