//! The HTML of report.html: no external resources, every value escaped.

use super::Hotspot;

/// One row of the report's stage table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StageRow {
    /// The stage folder name.
    pub name: String,
    /// The status label, as the run reports it ("done", "reused", "skipped: ...").
    pub status: String,
    /// Seconds spent in this run.
    pub seconds: f64,
    /// Seconds the stage's work took when it was done.
    pub work_seconds: f64,
    /// The stage's notes (its non-object values are shown as facts).
    pub notes: serde_json::Value,
}

/// A picture in the report.
pub struct Figure {
    /// The image file, relative to the report.
    pub src: String,
    /// The caption (also the image's alt text).
    pub caption: String,
}

/// The report's 3D model section.
pub enum Viewer {
    /// sherd's own WebGL viewer (no network, no npm) on this GLB: a relative path or a data URI.
    Sherd {
        /// The GLB: a path relative to the report, or a data URI.
        glb: String,
    },
    /// No viewer, and why.
    Missing(String),
}

/// Everything the page shows.
pub struct Page<'a> {
    /// The artefact's name (title and heading).
    pub artefact: &'a str,
    /// The stage table's rows.
    pub stages: &'a [StageRow],
    /// Total seconds of the run (the table's last row).
    pub total_seconds: f64,
    /// The pictures.
    pub figures: &'a [Figure],
    /// The targets, listed in a table.
    pub hotspots: &'a [Hotspot],
    /// The 3D viewer, or why there is none.
    pub viewer: &'a Viewer,
}

/// Escapes text for HTML content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn notes_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Object(m) => m
            .iter()
            .filter(|(_, v)| !v.is_object())
            .map(|(k, v)| format!("{k}: {v}"))
            .collect::<Vec<_>>()
            .join(", "),
        serde_json::Value::Null => String::new(),
        other => other.to_string(),
    }
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em;color:#222;background:#fafafa}\
table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:left}\
td.num{text-align:right}figure{display:inline-block;margin:6px;vertical-align:top}\
figure img{max-width:480px;border:1px solid #ccc;background:#fff}\
figcaption{font-size:small;max-width:480px}.note{color:#666}";

/// The whole page.
pub fn page(p: &Page) -> String {
    let mut s = String::new();
    s.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n");
    s.push_str(&format!(
        "<title>sherd report: {}</title>\n<style>{STYLE}</style>\n",
        escape(p.artefact)
    ));
    s.push_str("</head><body>\n");
    s.push_str(&format!("<h1>sherd report: {}</h1>\n", escape(p.artefact)));
    s.push_str("<h2>Stages</h2>\n<table><tr><th>stage</th><th>status</th><th>this run (s)</th><th>work (s)</th><th>facts</th></tr>\n");
    for r in p.stages {
        s.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td class=\"num\">{:.2}</td><td class=\"num\">{:.2}</td><td>{}</td></tr>\n",
            escape(&r.name),
            escape(&r.status),
            r.seconds,
            r.work_seconds,
            escape(&notes_text(&r.notes))
        ));
    }
    s.push_str(&format!(
        "<tr><th>total</th><td></td><td class=\"num\">{:.2}</td><td></td><td></td></tr></table>\n",
        p.total_seconds
    ));
    s.push_str("<h2>Pictures</h2>\n");
    if p.figures.is_empty() {
        s.push_str("<p class=\"note\">No pictures: no model was reconstructed.</p>\n");
    }
    for f in p.figures {
        s.push_str(&format!(
            "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>\n",
            escape(&f.src),
            escape(&f.caption),
            escape(&f.caption)
        ));
    }
    s.push_str("<h2>3D model</h2>\n");
    match p.viewer {
        Viewer::Sherd { glb } => {
            s.push_str(&super::viewer::enriched_viewer_html(glb));
            if !glb.starts_with("data:") {
                s.push_str("<p class=\"note\">The model is too large to embed: serve this folder over HTTP (for example <code>python3 -m http.server</code> in it) for the viewer; the pictures above work from a file.</p>\n");
            }
        }
        Viewer::Missing(why) => {
            s.push_str(&format!(
                "<p class=\"note\">No 3D viewer: {}.</p>\n",
                escape(why)
            ));
        }
    }
    if !p.hotspots.is_empty() {
        s.push_str("<h2>Targets</h2>\n<table><tr><th>kind</th><th>label</th><th>position (model units)</th></tr>\n");
        for h in p.hotspots {
            let [x, y, z] = h.position_in_model;
            s.push_str(&format!(
                "<tr><td>{}</td><td>{}</td><td>{x:.4} {y:.4} {z:.4}</td></tr>\n",
                h.kind,
                escape(&h.label)
            ));
        }
        s.push_str("</table>\n");
    }
    s.push_str("</body></html>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_escaped_and_the_viewer_only_appears_with_a_model() {
        let rows = [StageRow {
            name: "01_<x>".into(),
            status: "done".into(),
            seconds: 1.0,
            work_seconds: 1.0,
            notes: serde_json::json!({"a": "\"q\""}),
        }];
        let spots = [Hotspot {
            label: "T1".into(),
            kind: "pXRF",
            position_in_model: [1.0, 2.0, 3.0],
            normal: [0.0, 0.0, 1.0],
        }];
        let missing = Viewer::Missing("none".into());
        let page_missing = page(&Page {
            artefact: "a&b",
            stages: &rows,
            total_seconds: 1.0,
            figures: &[],
            hotspots: &spots,
            viewer: &missing,
        });
        assert!(page_missing.contains("01_&lt;x&gt;") && page_missing.contains("a&amp;b"));
        assert!(!page_missing.contains("<canvas") && !page_missing.contains("<script"));
        let mv = Viewer::Sherd {
            glb: "enriched.glb".into(),
        };
        let with = page(&Page {
            artefact: "a",
            stages: &rows,
            total_seconds: 1.0,
            figures: &[],
            hotspots: &spots,
            viewer: &mv,
        });
        assert!(with.contains("<td>T1</td><td>1.0000 2.0000 3.0000</td>"));
        assert!(with.contains("<canvas") && with.contains("enriched.glb"));
        assert!(!with.contains("http://") && !with.contains("https://"));
    }
}
