//! `haemolab batch`: a row is the same run as `simulate`, the output does not
//! depend on `--jobs`, bad rows get a status and the others run, the Parquet
//! output holds the CSV's values.

// `haemolab batch` and the `csv` crate are native only.
#![cfg(not(target_arch = "wasm32"))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::process::Command;

fn haemolab(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_haemolab")).args(args).output().expect("run haemolab")
}

/// stdout of a successful run.
fn stdout(args: &[&str]) -> String {
    let out = haemolab(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// The CSV as a list of rows, each column name → cell.
fn parse_csv(csv_text: &str) -> Vec<BTreeMap<String, String>> {
    let mut reader = csv::Reader::from_reader(csv_text.as_bytes());
    let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    reader.records().map(|r| header.iter().cloned().zip(r.unwrap().iter().map(String::from)).collect()).collect()
}

fn temp_file(name: &str, text: &str) -> String {
    let dir = std::env::temp_dir().join(format!("haemolab-batch-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

/// Every metric of `simulate`'s JSON equals the batch row's cell exactly (both print f64s in full).
fn assert_row_is_simulate(row: &BTreeMap<String, String>, model: &str, scenario: Option<&str>, sets: &[(&str, f64)]) {
    let mut args: Vec<String> = vec!["simulate".into(), "--model".into(), model.into()];
    if let Some(s) = scenario {
        args.extend(["--scenario".into(), s.into()]);
    }
    for (name, value) in sets {
        args.extend(["--set".into(), format!("{name}={value}")]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let json: serde_json::Value = serde_json::from_str(&stdout(&args)).unwrap();
    assert_eq!(row["status"], "ok", "{row:?}");
    assert_eq!(json["converged"], true);
    let metrics = json["metrics"].as_object().unwrap();
    assert!(metrics.len() > 20, "{} metrics", metrics.len());
    for (key, value) in metrics {
        let cell = row.get(key).unwrap_or_else(|| panic!("batch has no column {key}"));
        match value.as_f64() {
            Some(v) => assert_eq!(cell.parse::<f64>().unwrap(), v, "{key}: batch {cell}, simulate {v}"),
            None => assert_eq!(cell, "", "{key}: simulate null"),
        }
    }
    assert_eq!(row["settle_beats"], json["settle"]["beats"].to_string());
}

#[test]
fn a_batch_row_is_the_simulate_run_of_its_parameters() {
    let out = stdout(&[
        "batch",
        "--model",
        "six",
        "--grid",
        "sys.resistance=0.9:1.5:2",
        "--grid",
        "heart_rate=65:95:2",
        "--jobs",
        "2",
    ]);
    let rows = parse_csv(&out);
    assert_eq!(rows.len(), 4);
    // The first axis varies slowest.
    let expected = [(0.9, 65.0), (0.9, 95.0), (1.5, 65.0), (1.5, 95.0)];
    for (row, (r, hr)) in rows.iter().zip(expected) {
        assert_eq!(row["sys.resistance"].parse::<f64>().unwrap(), r);
        assert_eq!(row["heart_rate"].parse::<f64>().unwrap(), hr);
        assert_eq!(row["hr_bpm"].parse::<f64>().unwrap().round(), hr);
    }
    assert_row_is_simulate(&rows[1], "six", None, &[("sys.resistance", 0.9), ("heart_rate", 95.0)]);
    assert_row_is_simulate(&rows[2], "six", None, &[("sys.resistance", 1.5), ("heart_rate", 65.0)]);
    // A scenario applies to every row.
    let samples = temp_file("scenario.csv", "lv.ees\n0.6\n");
    let out = stdout(&["batch", "--model", "three", "--scenario", "hypertension", "--samples", &samples]);
    assert_row_is_simulate(&parse_csv(&out)[0], "three", Some("hypertension"), &[("lv.ees", 0.6)]);
}

const MIXED: &str = "heart_rate,av.resistance,lv.ees,ao.compliance
# one good row, then one of each failure, then good ones again
80,0.02,0.75,1.36
1000,0.02,0.75,1.36
80,,0.75,1.36
80,0.0001,1000,0.01
70,0.03,0.9,1.2
95,0.02,0.6,1.5
";

#[test]
fn bad_rows_get_a_status_and_a_reason_and_the_others_run() {
    let samples = temp_file("mixed.csv", MIXED);
    let out = haemolab(&["batch", "--model", "six", "--samples", &samples, "--jobs", "2"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("6 rows") && stderr.contains("3 ok, 0 not_converged, 1 unstable, 2 rejected"), "{stderr}");
    let rows = parse_csv(&String::from_utf8(out.stdout).unwrap());
    let status: Vec<&str> = rows.iter().map(|r| r["status"].as_str()).collect();
    assert_eq!(status, ["ok", "rejected", "rejected", "unstable", "ok", "ok"]);
    assert_eq!(rows[1]["reason"], "parameter \"heart_rate\": Heart rate must be within [10, 300] bpm, got 1000");
    assert_eq!(rows[2]["reason"], "parameter \"av.resistance\": no value (an empty cell or NaN)");
    assert!(rows[3]["reason"].starts_with("the simulation became unstable"), "{}", rows[3]["reason"]);
    for r in [1, 2, 3] {
        assert_eq!(rows[r]["sv_ml"], "", "row {r} has no read-outs");
    }
    for r in [0, 4, 5] {
        assert_eq!(rows[r]["reason"], "");
        let sv: f64 = rows[r]["sv_ml"].parse().unwrap();
        assert!((40.0..120.0).contains(&sv), "row {r}: SV {sv}");
    }
    // The rows around the bad ones are what they would be alone.
    assert_row_is_simulate(
        &rows[4],
        "six",
        None,
        &[("heart_rate", 70.0), ("av.resistance", 0.03), ("lv.ees", 0.9), ("ao.compliance", 1.2)],
    );
}

#[test]
fn the_output_is_the_same_for_one_and_two_jobs() {
    let samples = temp_file("jobs.csv", MIXED);
    let one = stdout(&["batch", "--model", "six", "--samples", &samples, "--jobs", "1"]);
    let two = stdout(&["batch", "--model", "six", "--samples", &samples, "--jobs", "2"]);
    assert_eq!(one, two);
    let out = temp_file("out.csv", "");
    let none = stdout(&["batch", "--model", "six", "--samples", &samples, "--jobs", "2", "--out", &out]);
    assert_eq!(none, "", "with --out nothing goes to stdout");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), one);
}

#[test]
fn errors_that_concern_every_row_stop_before_any_runs() {
    let samples = temp_file("unknown.csv", "sys.resistance,no.such\n1,2\n");
    let cases: [(&[&str], &str); 12] = [
        (&["batch", "--grid", "heart_rate=60:80:2"], "batch needs --model"),
        (&["batch", "--model", "six"], "batch needs --samples FILE.csv or at least one --grid"),
        (&["batch", "--model", "nope", "--grid", "heart_rate=60:80:2"], "nope"),
        (&["batch", "--model", "six", "--samples", &samples], "parameter \"no.such\""),
        (&["batch", "--model", "six", "--grid", "heart_rate=60:80"], "--grid expects NAME=LO:HI:N"),
        (&["batch", "--model", "six", "--grid", "heart_rate=60:80:2", "--jobs", "0"], "--jobs must be within"),
        (&["batch", "--model", "six", "--grid", "heart_rate=60:80:2", "--out", "x.json"], "FILE.csv or FILE.parquet"),
        (
            &["batch", "--model", "six", "--grid", "heart_rate=60:80:2", "--max-beats", "0"],
            "--max-beats must be within",
        ),
        (&["batch", "--model", "six", "--grid", "heart_rate=60:80:2", "--max-beats", "2001"], "[1, 2000], got 2001"),
        (&["batch", "--model", "six", "--grid", "heart_rate=60:80:2", "--max-beats", "2.5"], "not a whole number"),
        (
            &["batch", "--model", "ursino", "--grid", "heart_rate=60:80:2", "--max-beats", "50"],
            "ursino has a baroreflex",
        ),
        (&["batch", "--model", "six", "--grid", "a=1:2:1000", "--grid", "b=1:2:1000001"], "N must be a whole number"),
    ];
    for (args, message) in cases {
        let out = haemolab(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(out.stdout.is_empty(), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
    let help = stdout(&["batch", "--help"]);
    assert!(help.contains("[--jobs N] [--max-beats N] [--out FILE.csv|FILE.parquet]"), "{help}");
    assert!(help.contains("--max-beats bounds each row's settle"), "{help}");
    let out = haemolab(&["batch", "--model", "six", "--grid", "heart_rate=60:80:1000", "--grid", "lv.ees=0.5:1:1001"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("a batch takes at most 1000000"));
}

#[test]
fn a_row_over_its_beat_limit_is_not_converged_and_the_others_run() {
    // At 180 bpm the beat is not a whole number of steps: the shot orbit repeats only
    // approximately and the settle finishes beat by beat, 28 beats in all; at 60 and
    // 120 bpm shooting converges in 15–16 (the `settle_beats` asserted below).
    let grid = ["batch", "--model", "six", "--grid", "heart_rate=60:180:3", "--jobs", "2"];
    let out = haemolab(&[&grid[..], &["--max-beats", "20"]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("2 ok, 1 not_converged, 0 unstable, 0 rejected"), "{stderr}");
    let rows = parse_csv(&String::from_utf8(out.stdout).unwrap());
    let status: Vec<&str> = rows.iter().map(|r| r["status"].as_str()).collect();
    assert_eq!(status, ["ok", "ok", "not_converged"]);
    let slow = &rows[2];
    assert_eq!(slow["settle_beats"], "20", "finished beat by beat: it stops at the limit");
    let reason = &slow["reason"];
    assert!(reason.starts_with("no steady state within the limit of 20 beats (20 run, residual "), "{reason}");
    assert!(reason.contains("tolerance 1e-6") && reason.contains("finished beat by beat"), "{reason}");
    let residual: f64 = slow["residual"].parse().unwrap();
    assert!(residual > 1e-6 && residual < 1e-3, "residual {residual}");
    // The read-outs are of the last beat run: there, and near the steady state's.
    assert_eq!(slow["hr_bpm"].parse::<f64>().unwrap().round(), 180.0);
    let sv: f64 = slow["sv_ml"].parse().unwrap();
    // The rows within the limit are what `simulate` gives them (its limit is 2000).
    assert_row_is_simulate(&rows[0], "six", None, &[("heart_rate", 60.0)]);
    assert_row_is_simulate(&rows[1], "six", None, &[("heart_rate", 120.0)]);
    for r in [0, 1] {
        let beats: u64 = rows[r]["settle_beats"].parse().unwrap();
        assert!(beats < 20, "row {r}: {beats} beats");
    }
    // Without the limit the same row converges: the limit is what stopped it.
    let rows = parse_csv(&stdout(&grid));
    assert_eq!(rows[2]["status"], "ok");
    let beats: u64 = rows[2]["settle_beats"].parse().unwrap();
    assert!((21..100).contains(&beats), "{beats} beats");
    let settled: f64 = rows[2]["sv_ml"].parse().unwrap();
    assert!((sv - settled).abs() < 1e-3 * settled, "SV {sv} after 20 beats, {settled} at the steady state");
    assert_row_is_simulate(&rows[2], "six", None, &[("heart_rate", 180.0)]);
}

/// Every cell of the Parquet file `path` against the CSV `csv_text`: the same
/// columns in the same order, the same rows; a number bit for bit, an empty
/// cell a null, text as text. Returns the numbers and nulls it compared.
fn assert_parquet_is_csv(path: &str, csv_text: &str) -> (usize, usize) {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    let mut csv_reader = csv::Reader::from_reader(csv_text.as_bytes());
    let header: Vec<String> = csv_reader.headers().unwrap().iter().map(String::from).collect();
    let names: Vec<String> =
        reader.metadata().file_metadata().schema_descr().columns().iter().map(|c| c.name().to_string()).collect();
    assert_eq!(names, header);
    let records: Vec<csv::StringRecord> = csv_reader.records().map(Result::unwrap).collect();
    assert_eq!(reader.metadata().file_metadata().num_rows(), records.len() as i64);
    let (mut numbers, mut nulls) = (0, 0);
    for (i, (row, record)) in reader.get_row_iter(None).unwrap().zip(&records).enumerate() {
        let row = row.unwrap();
        let fields: Vec<(&String, &Field)> = row.get_column_iter().collect();
        assert_eq!(fields.len(), record.len(), "row {i}");
        for ((name, field), cell) in fields.into_iter().zip(record) {
            match field {
                Field::Null => {
                    assert_eq!(cell, "", "row {i} {name}: null in Parquet, \"{cell}\" in the CSV");
                    nulls += 1;
                }
                Field::Double(v) => {
                    let c: f64 = cell.parse().unwrap_or_else(|_| panic!("row {i} {name}: {v} vs \"{cell}\""));
                    assert_eq!(v.to_bits(), c.to_bits(), "row {i} {name}: Parquet {v:e}, CSV {cell}");
                    numbers += 1;
                }
                Field::Long(n) => assert_eq!(n.to_string(), cell, "row {i} {name}"),
                Field::Str(s) => {
                    assert!(name == "status" || name == "reason", "{name} is text");
                    assert_eq!(s, cell, "row {i} {name}");
                }
                other => panic!("row {i} {name}: unexpected {other:?}"),
            }
        }
    }
    (numbers, nulls)
}

#[test]
fn parquet_holds_the_csv_values_bit_for_bit() {
    // MIXED has a missing parameter, rejected and unstable rows (empty read-outs) and ok rows.
    let samples = temp_file("parquet.csv", MIXED);
    let csv_text = stdout(&["batch", "--model", "six", "--samples", &samples, "--jobs", "1"]);
    let one = temp_file("one.parquet", "");
    let two = temp_file("two.PARQUET", "");
    for (path, jobs) in [(&one, "1"), (&two, "2")] {
        let out = stdout(&["batch", "--model", "six", "--samples", &samples, "--jobs", jobs, "--out", path]);
        assert_eq!(out, "", "with --out nothing goes to stdout");
    }
    let bytes = std::fs::read(&one).unwrap();
    assert_eq!(&bytes[..4], b"PAR1");
    assert_eq!(bytes, std::fs::read(&two).unwrap(), "the same file for 1 and 2 jobs");
    let (numbers, nulls) = assert_parquet_is_csv(&one, &csv_text);
    assert!(numbers > 100 && nulls > 50, "{numbers} numbers, {nulls} nulls: the check saw both");
    // A grid, with a not_converged row (read-outs of its last beat) among ok ones.
    let args = ["batch", "--model", "six", "--grid", "heart_rate=60:180:3", "--grid", "lv.ees=0.6:1:2"];
    let grid = temp_file("grid.parquet", "");
    let csv_text = stdout(&[&args[..], &["--max-beats", "20"]].concat());
    assert!(csv_text.contains(",not_converged,"));
    assert_eq!(stdout(&[&args[..], &["--max-beats", "20", "--out", &grid]].concat()), "");
    assert!(assert_parquet_is_csv(&grid, &csv_text).0 > 300);
}

#[test]
fn an_output_file_that_cannot_be_written_stops_before_any_row_runs() {
    let dir = std::env::temp_dir().join(format!("haemolab-batch-test-{}", std::process::id()));
    let folder = dir.join("a-folder.parquet");
    std::fs::create_dir_all(&folder).unwrap();
    let missing = dir.join("no-such-folder").join("out.parquet");
    for path in [folder.to_string_lossy().into_owned(), missing.to_string_lossy().into_owned()] {
        let out = haemolab(&["batch", "--model", "six", "--grid", "heart_rate=60:80:2", "--out", &path]);
        assert_eq!(out.status.code(), Some(1), "{path}");
        assert!(out.stdout.is_empty());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.starts_with(&format!("haemolab: error: cannot write \"{path}\": ")), "{stderr}");
        assert!(!stderr.contains("rows in"), "no row ran: {stderr}");
    }
}
