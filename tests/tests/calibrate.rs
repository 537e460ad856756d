//! `wheelgrid calibrate` on the study's run and on bad files, as a user runs it.

use std::io::Write;
use wheelgrid_tests::{run, stderr, stdout};

#[test]
fn the_papers_run_gives_its_coefficients_and_row_lengths() {
    let out = run(
        "wheelgrid",
        &[
            "calibrate",
            "examples/paper-calibration.csv",
            "--spacing",
            "25",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("u = 3.8036 %"), "{text}");
    assert!(text.contains("u = 3.8337 %"), "{text}");
    assert!(text.contains("least-squares scale k = 1.036273"), "{text}");
    // Pole 1 of the encoder: 26.12 m raw, 4.48 % off, 25.127 m corrected.
    assert!(
        text.contains("1      25.00      26.12    4.4800         25.127"),
        "{text}"
    );
    // Uncorrected, 40 m cells at 6 % support 50 m rows; corrected, the whole 150 m run.
    let encoder_row = text
        .lines()
        .find(|l| l.trim_start().starts_with("encoder "))
        .expect("encoder row");
    assert_eq!(
        encoder_row.split_whitespace().collect::<Vec<_>>(),
        ["encoder", "150", "m+", "50", "m"]
    );
}

#[test]
fn longer_cells_support_longer_rows() {
    let args = |cell: &'static str| {
        vec![
            "calibrate",
            "examples/paper-calibration.csv",
            "--spacing",
            "25",
            "--cell-length",
            cell,
            "--json",
        ]
    };
    let uncorrected = |cell| {
        let out = run("wheelgrid", &args(cell));
        assert!(out.status.success(), "{}", stderr(&out));
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON output");
        json["capacity_uncorrected"]["sensors"]["encoder"]["max_row_length_m"]
            .as_f64()
            .expect("a length")
    };
    // Uncorrected encoder errors: 1.12, 1.96, 2.66, 3.80 m. 6 % of 40 m is 2.4, of 50 m 3.0,
    // of 70 m 4.2.
    assert_eq!(uncorrected("40"), 50.0);
    assert_eq!(uncorrected("50"), 75.0);
    assert_eq!(uncorrected("70"), 100.0);
}

#[test]
fn json_output_has_the_api_shape() {
    let out = run(
        "wheelgrid",
        &[
            "calibrate",
            "examples/paper-calibration.csv",
            "--spacing",
            "25",
            "--json",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON output");
    let encoder = &json["calibration"]["sensors"]["encoder"];
    assert!((encoder["coefficient"].as_f64().expect("u") - 0.038036).abs() < 5e-7);
    assert_eq!(encoder["poles"][0]["pole"], 1);
    assert_eq!(encoder["poles"][0]["true_m"], 25.0);
    assert_eq!(json["calibration"]["runs"], 1);
}

#[test]
fn a_bad_file_gets_every_bad_line_by_number() {
    let mut file = tempfile::NamedTempFile::new().expect("temp file");
    writeln!(
        file,
        "true_m,encoder_m,proximity_m\n25,26.12,26.14\n50,abc,52.02\n75,77.66\n80,80.1,80.2"
    )
    .expect("write");
    let out = run(
        "wheelgrid",
        &[
            "calibrate",
            file.path().to_str().expect("utf-8 path"),
            "--spacing",
            "25",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("line 3") && err.contains("abc"), "{err}");
    assert!(err.contains("line 4"), "{err}");
    assert!(err.contains("line 5") && err.contains("80"), "{err}");
    assert!(
        stdout(&out).is_empty(),
        "nothing is printed for a rejected file"
    );
}

#[test]
fn a_missing_file_says_which() {
    let out = run(
        "wheelgrid",
        &["calibrate", "no-such-run.csv", "--spacing", "25"],
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("no-such-run.csv"), "{}", stderr(&out));
}
