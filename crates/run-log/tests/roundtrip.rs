//! Written and read through the same type: CSV round trips exactly, refusals
//! name the file, line and column; the MCAP file read back with the `mcap`
//! crate's reader has the channels, counts and values of the CSV.

use std::collections::BTreeMap;

use run_log::mcap_log::{COMMON_TOPICS, FAULT_TOPIC, RIG_TOPICS, TRUTH_TOPIC};
use run_log::{CsvLog, LogError, McapLog, Meta, Record, RigChannels, Truth, read_csv};

fn sim_record(k: usize) -> Record<Truth> {
    let t = k as f64 * 0.01;
    let mut r = Record::<Truth> {
        t_s: t,
        ..Default::default()
    };
    for i in 0..6 {
        let x = (t + i as f64).sin();
        r.reference[i] = x;
        r.estimate[i] = x + 1e-3;
        r.leg_ref_m[i] = 1.3 + 0.1 * x;
        r.leg_meas_m[i] = 1.3 + 0.1 * x + 1e-4;
        r.force_n[i] = 1e4 * x;
        r.force_desired_n[i] = 1.1e4 * x;
        r.valve_v[i] = (12.0 * x).clamp(-10.0, 10.0);
        r.valve_requested_v[i] = 12.0 * x;
        r.u_a_v[i] = 11.0 * x;
        r.u_f_v[i] = x;
        r.fuzzy[i] = x.abs();
        r.flow_gain_scale[i] = 1.0 + 0.01 * x;
        r.ext.pose[i] = x - 2e-3;
        r.ext.leg_length_m[i] = 1.3 + 0.1 * x - 1e-4;
    }
    r.theta = core::array::from_fn(|j| 200.0 + j as f64 + t);
    // Values a hand-written writer gets wrong.
    r.theta[9] = 1e-300;
    r.u_f_v[5] = -0.0;
    r
}

fn rig_record(k: usize, trip: Option<&str>) -> Record<RigChannels> {
    let s = sim_record(k);
    Record {
        t_s: s.t_s - 1.0,
        reference: s.reference,
        estimate: s.estimate,
        leg_ref_m: s.leg_ref_m,
        leg_meas_m: s.leg_meas_m,
        force_n: s.force_n,
        force_desired_n: s.force_desired_n,
        valve_v: s.valve_v,
        valve_requested_v: s.valve_requested_v,
        u_a_v: s.u_a_v,
        u_f_v: s.u_f_v,
        fuzzy: s.fuzzy,
        flow_gain_scale: s.flow_gain_scale,
        theta: s.theta,
        ext: RigChannels {
            lvdt_v: s.leg_meas_m,
            hall_a: s.u_a_v,
            supply_bar: [Some(210.0), None, Some(209.5), Some(210.1), Some(0.0), None],
            tick: k as u64 + 1000,
            t_loop_s: s.t_s,
            state: "Active, tracking".into(),
            phase: 2,
            late_us: 12.5,
            missed: 0,
            fk_residual_mm: 1e-6,
            trip: trip.map(String::from),
        },
    }
}

fn meta() -> Meta {
    Meta::new("paper-sine", "afc", 0.01, "configs")
}

#[test]
fn sim_and_rig_logs_round_trip_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let sim: Vec<_> = (0..50).map(sim_record).collect();
    let p = dir.path().join("sim.csv");
    let mut w = CsvLog::create(&p, &meta()).unwrap();
    for r in &sim {
        w.write(r).unwrap();
    }
    w.finish().unwrap();
    let (m, back) = read_csv::<Truth>(&p).unwrap();
    assert_eq!(m, meta());
    assert_eq!(back, sim);
    assert!(back[0].u_f_v[5].is_sign_negative());

    // A trip text with a comma, quotes and a newline survives.
    let trip = "leg 3 \"LVDT\" stuck, 12 periods\nthen held";
    let rig: Vec<_> = (0..50)
        .map(|k| rig_record(k, (k >= 40).then_some(trip)))
        .collect();
    let p = dir.path().join("rig.csv");
    let mut w = CsvLog::create(&p, &meta()).unwrap();
    for r in &rig {
        w.write(r).unwrap();
    }
    w.finish().unwrap();
    let (_, back) = read_csv::<RigChannels>(&p).unwrap();
    assert_eq!(back, rig);
    assert_eq!(back[45].ext.trip.as_deref(), Some(trip));
    assert_eq!(back[0].ext.supply_bar[1], None);
}

#[test]
fn a_rig_log_has_no_truth_columns_and_a_sim_log_has_them() {
    let sim = Record::<Truth>::columns();
    let rig = Record::<RigChannels>::columns();
    assert!(sim.iter().any(|c| c == "true_z_m") && sim.iter().any(|c| c == "leg_true_m_6"));
    assert!(!rig.iter().any(|c| c.contains("true")));
    assert!(rig.iter().any(|c| c == "trip") && !sim.iter().any(|c| c == "trip"));
    // No column twice.
    for cols in [&sim, &rig] {
        let mut sorted = cols.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), cols.len());
    }
    // The header has as many columns as a written record has fields.
    let mut w = CsvLog::<_, RigChannels>::new(Vec::new(), &meta()).unwrap();
    w.write(&rig_record(1, Some("x"))).unwrap();
    let text = String::from_utf8(w.finish().unwrap()).unwrap();
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let lens: Vec<usize> = csv.records().map(|r| r.unwrap().len()).collect();
    assert_eq!(lens, vec![rig.len(), rig.len()]);
}

#[test]
fn refusals_name_the_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sim.csv");
    let mut w = CsvLog::create(&p, &meta()).unwrap();
    for k in 0..3 {
        w.write(&sim_record(k)).unwrap();
    }
    w.finish().unwrap();
    let text = std::fs::read_to_string(&p).unwrap();

    // Read as the other kind.
    let err = read_csv::<RigChannels>(&p).unwrap_err();
    assert!(
        matches!(&err, LogError::Meta { key, line: 2, .. } if key == "kind"),
        "{err}"
    );
    // A renamed column.
    let bad = dir.path().join("renamed.csv");
    std::fs::write(&bad, text.replacen("est_z_m", "est_heave", 1)).unwrap();
    let err = read_csv::<Truth>(&bad).unwrap_err();
    match &err {
        LogError::Header {
            line,
            column,
            found,
            ..
        } => assert_eq!((*line, *column, found.as_str()), (7, 9, "est_heave")),
        e => panic!("{e}"),
    }
    assert!(
        err.to_string().contains("renamed.csv: line 7: column 10"),
        "{err}"
    );
    // A number that is not one, on the third record (line 10).
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<&str> = lines[9].split(',').collect();
    fields[1] = "oops";
    lines[9] = fields.join(",");
    let bad = dir.path().join("nan.csv");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let err = read_csv::<Truth>(&bad).unwrap_err();
    assert!(matches!(err, LogError::Csv { line: 10, .. }), "{err}");
    // A truncated file: the last record short.
    let bad = dir.path().join("short.csv");
    std::fs::write(&bad, &text[..text.len() - 40]).unwrap();
    let err = read_csv::<Truth>(&bad).unwrap_err();
    assert!(matches!(err, LogError::Csv { line: 10, .. }), "{err}");
}

/// Messages per topic, and the decoded JSON of each topic's `k`th message.
fn read_mcap(
    bytes: &[u8],
    k: usize,
) -> (BTreeMap<String, usize>, BTreeMap<String, serde_json::Value>) {
    let mut counts = BTreeMap::new();
    let mut kth = BTreeMap::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        let n = counts.entry(m.channel.topic.clone()).or_insert(0usize);
        if *n == k {
            kth.insert(
                m.channel.topic.clone(),
                serde_json::from_slice(&m.data).unwrap(),
            );
        }
        *n += 1;
    }
    (counts, kth)
}

#[test]
fn mcap_holds_what_the_record_holds_on_typed_channels() {
    let trip = "leg 2 force residual";
    let rig: Vec<_> = (0..30)
        .map(|k| rig_record(k, (k >= 20).then_some(trip)))
        .collect();
    let mut w = McapLog::new(std::io::Cursor::new(Vec::new()), &meta()).unwrap();
    for r in &rig {
        w.write(r).unwrap();
    }
    let bytes = w.finish().unwrap().into_inner();
    let (counts, kth) = read_mcap(&bytes, 0);
    let mut expected: BTreeMap<String, usize> = COMMON_TOPICS
        .iter()
        .chain(RIG_TOPICS.iter())
        .map(|t| (t.to_string(), 30))
        .collect();
    // The latched trip: one message, when it latched.
    expected.insert(FAULT_TOPIC.into(), 1);
    assert_eq!(counts, expected);
    assert_eq!(kth[FAULT_TOPIC]["trip"], trip);
    assert_eq!(kth[FAULT_TOPIC]["t_s"], rig[20].t_s);
    let r = &rig[0];
    assert_eq!(kth["/reference"]["pose"]["z_m"], r.reference[2]);
    assert_eq!(kth["/estimate"]["pose"]["yaw_rad"], r.estimate[5]);
    assert_eq!(kth["/legs"]["force_n"][3], r.force_n[3]);
    assert_eq!(kth["/valves"]["requested_v"][1], r.valve_requested_v[1]);
    assert_eq!(kth["/controller"]["theta_hat"][0], r.theta[0]);
    assert_eq!(
        kth["/rig/sensors"]["supply_bar"][1],
        serde_json::Value::Null
    );
    assert_eq!(kth["/rig/supervisor"]["state"], "Active, tracking");

    let sim: Vec<_> = (0..12).map(sim_record).collect();
    let mut w = McapLog::new(std::io::Cursor::new(Vec::new()), &meta()).unwrap();
    for r in &sim {
        w.write(r).unwrap();
    }
    let bytes = w.finish().unwrap().into_inner();
    let (counts, kth) = read_mcap(&bytes, 7);
    assert_eq!(counts.len(), 6);
    assert_eq!(counts[TRUTH_TOPIC], 12);
    assert_eq!(kth[TRUTH_TOPIC]["pose"]["z_m"], sim[7].ext.pose[2]);
    // Log time is the simulated time.
    let first = mcap::MessageStream::new(&bytes)
        .unwrap()
        .nth(6 * 7)
        .unwrap()
        .unwrap();
    assert_eq!(first.log_time, (sim[7].t_s * 1e9) as u64);
}

/// The messages of `e` and of each `source()` below it, outermost first.
fn chain(e: &(dyn std::error::Error + 'static)) -> Vec<String> {
    let mut out = vec![e.to_string()];
    let mut at = e.source();
    while let Some(c) = at {
        out.push(c.to_string());
        at = c.source();
    }
    out
}

/// A program that prints every error of the chain (anyhow's `{:#}`, or a
/// walk over `source()`) says each cause once: the OS error of a missing
/// file, the csv crate's of a bad number, serde_json's, and each message
/// still names its file.
#[test]
fn each_cause_is_said_once_along_the_error_chain() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such.csv");
    let io = read_csv::<Truth>(&missing).unwrap_err();
    let p = dir.path().join("sim.csv");
    let mut w = CsvLog::create(&p, &meta()).unwrap();
    w.write(&sim_record(0)).unwrap();
    w.finish().unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    let bad = dir.path().join("bad.csv");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let record = lines.len() - 1;
    let mut fields: Vec<&str> = lines[record].split(',').collect();
    fields[1] = "oops";
    lines[record] = fields.join(",");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let csv = read_csv::<Truth>(&bad).unwrap_err();
    assert!(matches!(csv, LogError::Csv { .. }), "{csv}");
    let json = LogError::Json {
        path: "m.mcap".into(),
        source: serde_json::from_str::<f64>("[").unwrap_err(),
    };
    for (e, file) in [(&io, "no-such.csv"), (&csv, "bad.csv"), (&json, "m.mcap")] {
        let c = chain(e);
        assert!(c.len() >= 2, "no source: {c:?}");
        assert!(c[0].contains(file), "{c:?}");
        let all = c.join(": ");
        for cause in &c[1..] {
            assert_eq!(all.matches(cause.as_str()).count(), 1, "{all}");
        }
    }
}
