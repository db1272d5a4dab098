//! `sweep-bench accuracy` end to end on a tiny run: the Cornell box at
//! 32×32, 2 frames, budgets of 1 and 2 s, pt and pmcer, against a 1024-spp
//! reference rendered into a temporary cache. Checks that the CSV is well
//! formed, that measured time grows with the budget, that the error at the
//! largest budget is below the error at the smallest, and that equal
//! budgets take equal time across integrators (within 10%); once with the
//! integrators one after another, once side by side (`--concurrent`).
//!
//! Why the error check is sound: relMSE ≈ c/N + (reference floor), N the
//! samples per pixel. Doubling the time roughly doubles N, so the expected
//! error falls by about half (a 1 s run gets a few tens of spp, so the
//! 1024-spp reference's floor is a few percent of its error). The relMSE estimate over 2 × 1024 pixels × 3
//! channels has a relative spread of a few percent, so "2 s below 1 s" fails
//! only if the error stopped falling. We ask only for strictly below, not
//! for the halving.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

const COLUMNS: [&str; 9] =
    ["scene", "integrator", "budget_s", "seconds", "iterations", "relmse", "tvi_err", "tfe", "flicker_index"];

#[test]
fn accuracy_quick_is_well_formed_monotone_and_equal_time() {
    check(false);
}

/// The same checks with `--concurrent`: pt and pmcer side by side, each on
/// its share of the cores, calibrations and budgets in rounds.
#[test]
fn accuracy_quick_side_by_side_is_well_formed_monotone_and_equal_time() {
    check(true);
}

fn check(concurrent: bool) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let scene = root.join("scenes/cornell/cornell.gltf");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let refs = dir.path().join("refs");
    let status = Command::new(env!("CARGO_BIN_EXE_sweep-bench"))
        .args(["accuracy", "--scene"])
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .args(["--frames", "0..2", "--resolution", "32x32", "--budgets", "1,2", "--integrators", "pt,pmcer"])
        .arg("--refs")
        .arg(&refs)
        .args(["--ref-spp", "1024"])
        // Independent frames: with two frames sharing their noise (the
        // command line's default B = 4) the frame-averaged relMSE of one
        // run is a noisier statistic, and "2 s beats 1 s" is checked on it.
        .args(["--coherent-frames", "1"])
        .args(concurrent.then_some("--concurrent"))
        .status()
        .expect("run sweep-bench");
    assert!(status.success(), "sweep-bench accuracy failed: {status}");
    for f in ["accuracy.csv", "accuracy.md", "accuracy.json"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Plots need a TrueType font for their text (plot.rs); Debian's
    // fonts-dejavu-core provides the one looked for first.
    if Path::new("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf").exists() {
        for f in ["relmse.svg", "flicker.svg", "relmse.png", "flicker.png"] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
    }
    // The reference records its own standard error.
    let ref_dir = std::fs::read_dir(&refs).unwrap().next().unwrap().unwrap().path();
    assert!(ref_dir.join("frame_0000.stderr.exr").is_file() && ref_dir.join("frame_0001.acc").is_file());

    let mut rdr = csv::Reader::from_path(out.join("accuracy.csv")).unwrap();
    let header: Vec<String> = rdr.headers().unwrap().iter().map(str::to_string).collect();
    for c in COLUMNS {
        assert!(header.iter().any(|h| h == c), "column {c} missing from {header:?}");
    }
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    // integrator -> [(budget, seconds, relmse, tfe)]
    let mut by: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
    let mut n = 0;
    for rec in rdr.records() {
        let rec = rec.unwrap();
        assert_eq!(rec.len(), header.len(), "ragged row {rec:?}");
        let num = |c: &str| -> f64 {
            let v: f64 = rec[col(c)].parse().unwrap_or_else(|_| panic!("{c} = {:?} is not a number", &rec[col(c)]));
            assert!(v.is_finite() && v >= 0.0, "{c} = {v}");
            v
        };
        assert_eq!(&rec[col("scene")], "cornell");
        assert!(num("iterations") >= 1.0);
        assert!(num("flicker_index") <= 2.0);
        by.entry(rec[col("integrator")].to_string()).or_default().push((num("budget_s"), num("seconds"), num("relmse"), num("tfe")));
        n += 1;
    }
    assert_eq!(n, 4, "2 integrators × 2 budgets");
    assert_eq!(by.keys().cloned().collect::<Vec<_>>(), vec!["pmcer".to_string(), "pt".to_string()]);
    for (i, rows) in &mut by {
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Monotone in the time budget: measured time grows with it.
        for w in rows.windows(2) {
            assert!(w[1].1 > w[0].1, "{i}: {} s at budget {} vs {} s at budget {}", w[1].1, w[1].0, w[0].1, w[0].0);
        }
        let (first, last) = (rows.first().unwrap(), rows.last().unwrap());
        assert!(last.2 < first.2, "{i}: relMSE {} at {} s not below {} at {} s", last.2, last.0, first.2, first.0);
        // Each run is aimed at its budget (half an iteration early) and stops
        // within about one iteration of it; loose bounds, the machine is shared.
        for r in rows.iter() {
            assert!(r.1 >= 0.8 * r.0 && r.1 <= 1.25 * r.0, "{i}: budget {} s took {} s", r.0, r.1);
        }
    }
    // Equal budgets, equal time across integrators (within 10%).
    for k in 0..2 {
        let ts: Vec<f64> = by.values().map(|rows| rows[k].1).collect();
        let (lo, hi) = ts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &t| (a.min(t), b.max(t)));
        assert!((hi - lo) / hi <= 0.1, "budget {}: times {ts:?} differ by more than 10%", by.values().next().unwrap()[k].0);
    }
    // The ratio table holds pmcer's relMSE and TFE over pt's, budget by
    // budget, and the above-floor ratio (m − floor)/(m_pt − floor) with the
    // floor the CSV reports.
    let md = std::fs::read_to_string(out.join("accuracy.md")).unwrap();
    let table = md.split("## Ratios to `pt` at the same budget").nth(1).expect("ratio table missing");
    let mut rdr = csv::Reader::from_path(out.join("accuracy.csv")).unwrap();
    let recs: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    let get = |integrator: &str, budget: &str, c: &str| -> f64 {
        let r = recs
            .iter()
            .find(|r| &r[col("integrator")] == integrator && r[col("budget_s")].parse::<f64>().ok() == budget.parse::<f64>().ok())
            .unwrap();
        r[col(c)].parse().unwrap()
    };
    for budget in ["1", "2"] {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| pmcer | {budget} |")))
            .unwrap_or_else(|| panic!("no ratio row for budget {budget} in {table}"));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (m, b, f) = (get("pmcer", budget, "relmse"), get("pt", budget, "relmse"), get("pmcer", budget, "relmse_floor"));
        let ratio: f64 = cells[3].parse().unwrap();
        assert!((ratio - m / b).abs() <= 5e-4 + 1e-3 * m / b, "relMSE ratio {ratio} against {}", m / b);
        if m > f && b > f {
            let above: f64 = cells[4].parse().unwrap();
            let want = (m - f) / (b - f);
            assert!((above - want).abs() <= 5e-4 + 1e-3 * want, "above-floor ratio {above} against {want}");
        }
        let (t, tb) = (get("pmcer", budget, "tfe"), get("pt", budget, "tfe"));
        let tr: f64 = cells[7].parse().unwrap();
        assert!((tr - t / tb).abs() <= 5e-4 + 1e-3 * t / tb, "TFE ratio {tr} against {}", t / tb);
    }
}
