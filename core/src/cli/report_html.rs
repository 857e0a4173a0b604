//! `spirit report`'s page: one self-contained HTML file (no script, no outside reference; the
//! figures are PNG data: URIs) per set of recordings. Everything taken from a recording is
//! escaped: a recording is outside input.

use std::fmt::Write as _;

use base64::Engine as _;
use spirit_core::eval::Quantiles;
use spirit_core::report::{SessionReport, WrenchFigures};

/// `<`, `>`, `&`, `"` and `'` as entities.
fn esc(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A number with `digits` decimals, "—" when not finite.
fn num(v: f64, digits: usize) -> String {
    if v.is_finite() {
        let text = format!("{v:.digits$}");
        // −0.0 after rounding reads as a sign that is not there.
        match text.strip_prefix('-') {
            Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
            _ => text,
        }
    } else {
        "—".into()
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1} %", v * 100.0)
    } else {
        "—".into()
    }
}

fn mean_std(w: Option<&WrenchFigures>, torque: bool) -> String {
    match w {
        Some(w) if torque => format!("{} ± {}", num(w.mean_torque_nm, 2), num(w.std_torque_nm, 2)),
        Some(w) => format!("{} ± {}", num(w.mean_force_n, 2), num(w.std_force_n, 2)),
        None => "—".into(),
    }
}

const STYLE: &str = "body{font-family:sans-serif;margin:24px;color:#222;max-width:1500px}\
h1{font-size:22px}h2{font-size:18px;margin-top:28px;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;padding:3px 8px;\
text-align:left;font-size:13px}th{background:#f3f3f3}td.n{text-align:right}\
.problems{background:#fff3e0;border:1px solid #e0a040;padding:8px 16px}\
.bad{color:#b00020;font-weight:bold}.ok{color:#1b7a3a}img{max-width:100%}";

/// The page for `reports`, with each one's figure (`figures[i]`: file name, PNG bytes).
pub fn page(reports: &[SessionReport], figures: &[(String, Vec<u8>)]) -> String {
    let mut h = String::new();
    let title = match reports {
        [one] => format!("spirit session report — {}", one.source),
        many => format!("spirit session report — {} recordings", many.len()),
    };
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>{}</title><style>{STYLE}</style></head><body>\n<h1>{}</h1>\n",
        esc(&title),
        esc(&title)
    );
    if reports.len() > 1 {
        comparison(&mut h, reports);
    }
    for (i, r) in reports.iter().enumerate() {
        session(&mut h, i, r, figures.get(i));
    }
    h.push_str("</body></html>\n");
    h
}

/// A row of the comparison: its name and how each recording's value is written.
type Row = (&'static str, fn(&SessionReport) -> String);

/// One row per figure, one column per recording.
fn comparison(h: &mut String, reports: &[SessionReport]) {
    h.push_str("<h2 id=\"comparison\">Recordings compared</h2>\n<table id=\"comparison-table\"><tr><th>figure</th>");
    for (i, r) in reports.iter().enumerate() {
        let _ = write!(h, "<th>{} {}</th>", i + 1, esc(&r.source));
    }
    h.push_str("</tr>\n");
    let rows: [Row; 11] = [
        ("duration (s)", |r| num(r.duration_s, 1)),
        ("scenario", |r| {
            r.scenario
                .map_or("—".into(), |s| format!("{s:?}").to_lowercase())
        }),
        ("tasks ended / stretches", |r| {
            format!(
                "{} / {}",
                r.tasks.iter().filter(|t| t.ended).count(),
                r.tasks.len()
            )
        }),
        ("failures detected / injected", |r| {
            r.failures
                .as_ref()
                .map_or("—".into(), |f| format!("{} / {}", f.detected, f.injected))
        }),
        ("detection latency p50 / max (ms)", |r| {
            r.failures.as_ref().map_or("—".into(), |f| {
                format!(
                    "{} / {}",
                    num(f.latency_ms.p50, 0),
                    num(f.latency_ms.max, 0)
                )
            })
        }),
        ("guidance on (share of time)", |r| {
            r.authority
                .as_ref()
                .map_or("—".into(), |a| pct(a.assist_fraction))
        }),
        ("switches off per minute", |r| {
            r.authority
                .as_ref()
                .map_or("—".into(), |a| num(a.switches_off_per_min, 1))
        }),
        ("commanded ‖F‖ mean ± sd (N)", |r| {
            mean_std(r.commanded.as_ref(), false)
        }),
        ("commanded ‖τ‖ mean ± sd (N·m)", |r| {
            mean_std(r.commanded.as_ref(), true)
        }),
        ("pedal presses", |r| {
            r.pedal
                .as_ref()
                .map_or("0".into(), |p| p.presses.to_string())
        }),
        ("link gaps", |r| {
            r.link
                .iter()
                .map(|l| l.gaps.len())
                .sum::<usize>()
                .to_string()
        }),
    ];
    for (name, f) in rows {
        let _ = write!(h, "<tr><th>{name}</th>");
        for r in reports {
            let _ = write!(h, "<td class=\"n\">{}</td>", esc(&f(r)));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
}

fn quantiles_ms(q: &Quantiles) -> String {
    format!("{} / {} / {}", num(q.p50, 0), num(q.p99, 0), num(q.max, 0))
}

fn session(h: &mut String, i: usize, r: &SessionReport, figure: Option<&(String, Vec<u8>)>) {
    let n = i + 1;
    let _ = write!(
        h,
        "<section id=\"session-{n}\">\n<h2>{n}. {}</h2>\n",
        esc(&r.source)
    );
    let _ = writeln!(
        h,
        "<p>robot <b>{}</b> · {} s · {} messages{}{}</p>",
        esc(r.robot.as_deref().unwrap_or("—")),
        num(r.duration_s, 1),
        r.messages,
        r.scenario.map_or(String::new(), |s| format!(
            " · scenario {} ({}), seed {}",
            esc(&format!("{s:?}").to_lowercase()),
            esc(&r.variant.map_or(String::new(), |v| format!("{v:?}"))),
            r.seed.unwrap_or_default()
        )),
        if r.estimators.is_empty() {
            String::new()
        } else {
            let e: Vec<String> = r
                .estimators
                .iter()
                .map(|(m, c)| format!("{} ({c})", esc(m)))
                .collect();
            format!(" · estimator {}", e.join(", "))
        }
    );
    if !r.problems.is_empty() {
        h.push_str("<div class=\"problems\" id=\"problems\"><b>What this recording lacks or holds wrong</b><ul>\n");
        for p in &r.problems {
            let _ = writeln!(h, "<li>{}</li>", esc(p));
        }
        h.push_str("</ul></div>\n");
    }

    // The paper's Table II for one session.
    h.push_str("<h3>Summary (paper Table II for this session)</h3>\n<table class=\"summary\">\n");
    let mut row = |name: &str, value: String| {
        let _ = writeln!(
            h,
            "<tr><th>{name}</th><td class=\"n\">{}</td></tr>",
            esc(&value)
        );
    };
    row(
        "tasks: stretches ended / seen",
        format!(
            "{} / {}",
            r.tasks.iter().filter(|t| t.ended).count(),
            r.tasks.len()
        ),
    );
    row(
        "time in tasks (s)",
        num(r.tasks.iter().map(|t| t.duration_s).sum(), 1),
    );
    row(
        "commanded ‖F‖ mean ± sd (N)",
        mean_std(r.commanded.as_ref(), false),
    );
    row(
        "commanded ‖F‖ peak (N)",
        r.commanded
            .as_ref()
            .map_or("—".into(), |c| num(c.peak_force_n, 1)),
    );
    row(
        "commanded ‖τ‖ mean ± sd (N·m)",
        mean_std(r.commanded.as_ref(), true),
    );
    row("felt ‖F‖ mean ± sd (N)", mean_std(r.felt.as_ref(), false));
    if let Some(a) = &r.authority {
        row(
            "guidance on (share of control time)",
            pct(a.assist_fraction),
        );
        row(
            "guidance switched off",
            format!(
                "{} ({} per minute)",
                a.switches_off,
                num(a.switches_off_per_min, 1)
            ),
        );
    }
    if let Some(f) = &r.failures {
        row(
            "failures detected / injected",
            format!("{} / {}", f.detected, f.injected),
        );
        row(
            "detection latency p50 / p99 / max (ms)",
            quantiles_ms(&f.latency_ms),
        );
        if let Some(w) = f.within_bound {
            row(
                "detections within their bound",
                format!("{w} / {}", f.injected),
            );
        }
    }
    row(
        "pedal presses (time held)",
        r.pedal.as_ref().map_or("0".into(), |p| {
            format!("{} ({} s)", p.presses, num(p.held_s, 1))
        }),
    );
    h.push_str("</table>\n");

    if let Some((name, png)) = figure {
        let data = base64::engine::general_purpose::STANDARD.encode(png);
        let _ = writeln!(
            h,
            "<h3>Timeline</h3>\n<img id=\"timeline-{n}\" alt=\"α, tr Σ against β and force over the session ({})\" \
             src=\"data:image/png;base64,{data}\">",
            esc(name)
        );
    }

    if let Some(f) = &r.failures {
        h.push_str("<h3>Failure windows (declared by the recording)</h3>\n<table class=\"failures\"><tr><th>#</th><th>kind</th><th>onset (s)</th><th>length (s)</th><th>α = 1 after (ms)</th><th>bound (ms)</th><th>verdict</th></tr>\n");
        for (k, w) in f.windows.iter().enumerate() {
            let verdict = match (w.latency_ms, w.bound_ms) {
                (None, _) => "<span class=\"bad\">missed</span>",
                (Some(l), Some(b)) if l > b => "<span class=\"bad\">late</span>",
                (Some(_), Some(_)) => "<span class=\"ok\">within bound</span>",
                (Some(_), None) => "detected",
            };
            let _ = writeln!(
                h,
                "<tr><td class=\"n\">{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{verdict}</td></tr>",
                k + 1,
                esc(&format!("{:?}", w.kind)),
                num(w.onset_s, 2),
                num(w.duration_s, 2),
                w.latency_ms.map_or("—".into(), |l| num(l, 0)),
                w.bound_ms.map_or("—".into(), |b| num(b, 0)),
            );
        }
        h.push_str("</table>\n");
    }

    if r.failures.is_none() {
        h.push_str(
            "<h3>Failure windows</h3>\n<p id=\"no-failures\">This recording declares no failure windows \
             (no <code>spirit.session</code> metadata: a real robot's recording, or one made \
             before it was written), so detection latencies cannot be timed; switches off are \
             listed below with their reasons.</p>\n",
        );
    }

    if !r.uncertainty.is_empty() {
        h.push_str("<h3>tr Σ against β per mode</h3>\n<table class=\"uncertainty\"><tr><th>mode</th><th>β</th><th>tr Σ p50</th><th>p99</th><th>max</th><th>above β</th><th>ticks without an estimate</th></tr>\n");
        for u in &r.uncertainty {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"n\">{:.3e}</td><td class=\"n\">{:.3e}</td><td class=\"n\">{:.3e}</td><td class=\"n\">{:.3e}</td><td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
                esc(&u.mode),
                u.beta,
                u.metric.p50,
                u.metric.p99,
                u.metric.max,
                pct(u.above_beta_fraction),
                u.without_estimate
            );
        }
        h.push_str("</table>\n");
    }

    if !r.tasks.is_empty() {
        h.push_str("<h3>Tasks</h3>\n<table class=\"tasks\"><tr><th>mode</th><th>start (s)</th><th>length (s)</th><th>guidance on</th><th>ended</th></tr>\n");
        for t in &r.tasks {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{}</td></tr>",
                esc(&t.mode),
                num(t.start_s, 1),
                num(t.duration_s, 1),
                pct(t.assist_fraction),
                if t.ended {
                    "next task started"
                } else {
                    "unfinished when the recording ends"
                }
            );
        }
        h.push_str("</table>\n");
    }

    if let Some(a) = &r.authority {
        h.push_str("<h3>Guidance off, by reason (s)</h3>\n<table class=\"teleop\"><tr><th>reason</th><th>time (s)</th></tr>\n");
        for (reason, s) in &a.teleop_s_by_reason {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"n\">{}</td></tr>",
                esc(reason),
                num(*s, 2)
            );
        }
        h.push_str("</table>\n");
        if !a.switches_off_outside_failures.is_empty() {
            h.push_str("<h3>Switches off outside the declared failures</h3>\n<table class=\"outside\"><tr><th>source:reason</th><th>count</th></tr>\n");
            for (why, c) in &a.switches_off_outside_failures {
                let _ = writeln!(h, "<tr><td>{}</td><td class=\"n\">{c}</td></tr>", esc(why));
            }
            h.push_str("</table>\n");
        }
        let _ = writeln!(h, "<h3>α switches ({})</h3>", a.switches.len());
        switch_table(h, &a.switches, "switches");
        let _ = writeln!(h, "<h3>Refusals ({})</h3>", a.refusals.len());
        switch_table(h, &a.refusals, "refusals");
    }

    if let Some(p) = &r.pedal {
        let reqs: Vec<String> = p
            .requests
            .iter()
            .map(|(k, v)| format!("{} {v}", esc(k)))
            .collect();
        let _ = writeln!(
            h,
            "<h3>Pedal</h3>\n<p>{} presses, held {} s; request messages: {}</p>",
            p.presses,
            num(p.held_s, 2),
            if reqs.is_empty() {
                "none".into()
            } else {
                reqs.join(", ")
            }
        );
    }

    h.push_str("<h3>Link</h3>\n<table class=\"link\"><tr><th>topic</th><th>messages</th><th>rate (Hz)</th><th>median interval (ms)</th><th>longest (ms)</th><th>gaps</th></tr>\n");
    for l in &r.link {
        let gaps: Vec<String> = l
            .gaps
            .iter()
            .take(12)
            .map(|g| format!("{} ms at {} s", num(g.length_ms, 0), num(g.at_s, 1)))
            .collect();
        let more = l.gaps.len().saturating_sub(12);
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{}{}</td></tr>",
            esc(&l.topic),
            l.messages,
            num(l.rate_hz, 1),
            num(l.median_interval_ms, 1),
            num(l.longest_interval_ms, 0),
            if gaps.is_empty() {
                "none".into()
            } else {
                gaps.join("; ")
            },
            if more > 0 {
                format!("; {more} more")
            } else {
                String::new()
            }
        );
    }
    h.push_str("</table>\n</section>\n");
}

/// The first 500 rows: a long session's every switch would make the page unreadable, the JSON
/// has them all.
fn switch_table(h: &mut String, rows: &[spirit_core::report::Switch], class: &str) {
    if rows.is_empty() {
        h.push_str("<p>none</p>\n");
        return;
    }
    let _ = writeln!(
        h,
        "<table class=\"{class}\"><tr><th>t (s)</th><th>α</th><th>source</th><th>reason</th><th>detail</th><th>in a failure</th></tr>"
    );
    for s in rows.iter().take(500) {
        let _ = writeln!(
            h,
            "<tr><td class=\"n\">{}</td><td>{} → {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            num(s.at_s, 3),
            num(s.old_alpha, 2),
            num(s.new_alpha, 2),
            esc(&s.source),
            esc(&s.reason),
            esc(&s.detail),
            if s.in_failure { "yes" } else { "" }
        );
    }
    h.push_str("</table>\n");
    if rows.len() > 500 {
        let _ = writeln!(h, "<p>{} more in <code>--json</code></p>", rows.len() - 500);
    }
}
