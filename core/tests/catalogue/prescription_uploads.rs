//! The catalogue's bad CSV and JSON prescription uploads, on a field 3 cells along by 2
//! across: each with every problem it must get, the line and a fragment of `field: message`
//! of each.

use super::grid;
use wheelgrid_core::limits::DEFAULT_MAX_RATE;
use wheelgrid_core::prescription::{parse_csv, parse_json};
use wheelgrid_core::validate::BadLines;

/// The ceiling the uploads are checked under: the contract's default.
const MAX: f64 = DEFAULT_MAX_RATE;

/// An upload of the bad-input catalogue.
enum Upload {
    Csv(&'static [u8]),
    Json(&'static [u8]),
}

/// Checks that `input`, on a field 3 cells along by 2 across, is rejected with exactly
/// the problems `expected`: each a line and a fragment of `field: message`.
fn check(input: Upload, expected: &[(Option<u64>, &str)]) {
    let g = grid(3, 2);
    let (text, result) = match input {
        Upload::Csv(text) => (text, parse_csv(&g, text, "kg/ha", 0.0, MAX)),
        Upload::Json(text) => (text, parse_json(&g, text, MAX)),
    };
    let input = String::from_utf8_lossy(text);
    let problems = match result {
        Ok(p) => panic!("accepted {input:?} as {p:?}"),
        Err(BadLines(problems)) => problems,
    };
    let got: Vec<(Option<u64>, String)> = problems
        .iter()
        .map(|p| match &p.field {
            Some(field) => (p.line, format!("{field}: {}", p.message)),
            None => (p.line, p.message.clone()),
        })
        .collect();
    assert_eq!(got.len(), expected.len(), "{input:?} gave {got:#?}");
    for ((line, text), (want_line, fragment)) in got.iter().zip(expected) {
        assert_eq!(line, want_line, "{input:?} gave {got:#?}");
        assert!(
            text.contains(fragment),
            "{input:?}: {text:?} lacks {fragment:?}"
        );
    }
}

#[test]
fn bad_csv_is_rejected_with_every_line_named() {
    use Upload::Csv;
    check(Csv(b""), &[(None, "empty")]);
    check(Csv(b" \n\r\n "), &[(None, "empty")]);
    check(
        Csv(b"m,n,rate\n1,1,\xff\n"),
        &[(None, "not UTF-8 text (the first bad byte is on line 2)")],
    );
    check(Csv(b"\xff\xfem\0,\0n\0"), &[(None, "not UTF-8")]);
    check(Csv(b"m\0,\0n\0,\0r\0"), &[(None, "UTF-16")]);
    check(
        Csv(br#"{"cells":[]}"#),
        &[(None, "not CSV: this looks like JSON")],
    );
    check(Csv(b"m,n,rate\n"), &[(None, "header but no cells")]);
    check(Csv(b",,\n , ,\n"), &[(None, "no header line")]);
    check(
        Csv(b"1,1,180\n2,1,90\n"),
        &[(Some(1), "must be the header m,n,rate; found `1,1,180`")],
    );
    check(
        Csv(b"m,n,rate,note\n1,1,5,x\n"),
        &[(Some(1), "unknown column `note`")],
    );
    check(Csv(b"m,n,rate,\n"), &[(Some(1), "column 4 has no name")]);
    check(Csv(b"m,n\n1,1\n"), &[(Some(1), "missing column `rate`")]);
    check(
        Csv(b"m,m,rate\n"),
        &[
            (Some(1), "column `m` appears twice"),
            (Some(1), "missing column `n`"),
        ],
    );
    check(
        Csv(b"m,n,rate\nx,1,5\n"),
        &[(Some(2), "m: must be a whole number from 1, found `x`")],
    );
    check(
        Csv(b"m,n,rate\n1.0,1,5\n"),
        &[(Some(2), "m: must be a whole number from 1, found `1.0`")],
    );
    check(Csv(b"m,n,rate\n-1,1,5\n"), &[(Some(2), "found `-1`")]);
    check(
        Csv(b"m,n,rate\n0,1,5\n"),
        &[(Some(2), "m: cells are counted from 1")],
    );
    check(Csv(b"m,n,rate\n,1,5\n"), &[(Some(2), "m: is empty")]);
    check(
        Csv(b"m,n,rate\n4,1,5\n"),
        &[(Some(2), "m: 4 is outside the field, which is 3 cells along")],
    );
    check(
        Csv(b"m,n,rate\n1,3,5\n"),
        &[(
            Some(2),
            "n: 3 is outside the field, which is 2 cells across",
        )],
    );
    check(
        Csv(b"m,n,rate\n1,99999999999999999999,5\n"),
        &[(Some(2), "n: must be a whole number")],
    );
    check(
        Csv(b"m,n,rate\n1,1,-5\n"),
        &[(Some(2), "rate: must not be negative, found -5")],
    );
    check(
        Csv(b"m,n,rate\n1,1,NaN\n"),
        &[(Some(2), "rate: must be a finite number, found NaN")],
    );
    check(
        Csv(b"m,n,rate\n1,1,inf\n"),
        &[(Some(2), "rate: must be a finite number, found inf")],
    );
    check(
        Csv(b"m,n,rate\n1,1,1e400\n"),
        &[(Some(2), "rate: must be a finite number")],
    );
    check(
        Csv(b"m,n,rate\n1,1,lots\n"),
        &[(Some(2), "rate: must be a number, found `lots`")],
    );
    check(Csv(b"m,n,rate\n1,1,\n"), &[(Some(2), "rate: is empty")]);
    check(
        Csv(b"m,n,rate\n1,1\n"),
        &[(Some(2), "expected 3 columns (m,n,rate), found 2")],
    );
    check(Csv(b"m,n,rate\n1,1,180,5\n"), &[(Some(2), "decimal comma")]);
    check(
        Csv(b"m,n,rate\n1,2,5\n2,1,5\n1,2,7\n"),
        &[(
            Some(4),
            "cell (1, 2) is repeated: it was first given on line 2",
        )],
    );
    // Blank and comma-only lines are skipped but still counted, as an editor counts.
    check(
        Csv(b"m,n,rate\n\n1,1,5\n,,\n\n9,1,5\n"),
        &[(Some(6), "m: 9 is outside")],
    );
    check(
        Csv(b"m,n,rate\r\n1,1,5\r\n1,x,5\r\n"),
        &[(Some(3), "n: must be a whole number")],
    );
    // A quoted field over two lines: the next record starts on line 4.
    check(
        Csv(b"m,n,rate\n\"a\nb\",1,5\n1,1,x\n"),
        &[(Some(2), "m: must be"), (Some(4), "rate: must be")],
    );
    check(
        Csv(b"m,n,rate\n1,1,1\n1,2,1\n2,1,1\n2,2,1\n3,1,1\n3,2,1\n1,1,1\n1,2,1\n"),
        &[(
            Some(8),
            "more cells than the field has: it has 6 (3 along by 2 across); stopped reading here",
        )],
    );
}

#[test]
fn bad_json_is_rejected_with_every_path_named() {
    use Upload::Json;
    check(Json(b""), &[(None, "empty")]);
    check(Json(b"\xff{}"), &[(None, "not UTF-8")]);
    check(
        Json(b"m,n,rate\n1,1,180\n"),
        &[(None, "not JSON: this looks like CSV")],
    );
    check(
        Json(b"\"m\",\"n\",\"rate\"\n"),
        &[(None, "not JSON: this looks like CSV")],
    );
    check(
        Json(b"{\n\"cells\": [\n{\"m\":1 \"n\":1}\n]}"),
        &[(
            Some(3),
            "not valid JSON: expected `,` or `}` at line 3 column 8",
        )],
    );
    check(
        Json(b"{\"cells\":[]} x"),
        &[(Some(1), "trailing characters at line 1 column 14")],
    );
    check(
        Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":1e400}]}"),
        &[(Some(1), "cells[0].rate: must be a finite number, found inf")],
    );
    check(
        Json(b"[1, 2]"),
        &[(None, "must be a JSON object like {\"unit\"")],
    );
    check(Json(b"{}"), &[(None, "cells: is missing")]);
    check(
        Json(b"{\"cells\":[],\n\"defualt_rate\":150}"),
        &[(
            Some(2),
            "defualt_rate: unknown field: the fields are unit, default_rate and cells",
        )],
    );
    check(
        Json(b"{\"unit\":\"kg\",\"cells\":[]}"),
        &[(
            Some(1),
            "unit: must be a unit per hectare or acre such as kg/ha, L/ha, lb/ac or gal/ac, found `kg`",
        )],
    );
    check(
        Json(b"{\"unit\":\"/ha\",\"cells\":[]}"),
        &[(Some(1), "unit: must be a unit per hectare or acre")],
    );
    check(
        Json(b"{\"unit\":\"\",\"cells\":[]}"),
        &[(Some(1), "unit: must not be empty")],
    );
    check(
        Json(b"{\"unit\":\"kilograms of urea/ha\",\"cells\":[]}"),
        &[(Some(1), "unit: must be at most 16 characters, found 20")],
    );
    check(
        Json(b"{\"unit\":5,\"cells\":[]}"),
        &[(
            Some(1),
            "unit: must be a string such as \"kg/ha\", found `5`",
        )],
    );
    check(
        Json(b"{\"default_rate\":-1,\"cells\":[]}"),
        &[(Some(1), "default_rate: must not be negative, found -1")],
    );
    check(
        Json(b"{\"default_rate\":\"150\",\"cells\":[]}"),
        &[(Some(1), "default_rate: must be a number, found `\"150\"`")],
    );
    check(
        Json(b"{\"default_rate\":null,\"cells\":[]}"),
        &[(Some(1), "default_rate: must be a number, found `null`")],
    );
    check(
        Json(b"{\"cells\":[],\"cells\":[]}"),
        &[(Some(1), "cells: appears twice")],
    );
    check(
        Json(b"{\"cells\":{\"m\":1}}"),
        &[(Some(1), "cells: must be a list like [{\"m\":1")],
    );
    check(
        Json(b"{\"cells\":[[1,1,180]]}"),
        &[(
            Some(1),
            "cells[0]: must be an object like {\"m\":1,\"n\":1,\"rate\":180}, found `[1,1,180]`",
        )],
    );
    check(
        Json(b"{\"cells\":[{\"m\":1,\"n\":1}]}"),
        &[(Some(1), "cells[0].rate: is missing")],
    );
    check(
        Json(b"{\"cells\":[{\"m\":1.5,\"n\":1,\"rate\":2}]}"),
        &[(
            Some(1),
            "cells[0].m: must be a whole number from 1, found `1.5`",
        )],
    );
    check(
        Json(b"{\"cells\":[{\"m\":\"1\",\"n\":1,\"rate\":2}]}"),
        &[(
            Some(1),
            "cells[0].m: must be a whole number from 1, found `\"1\"`",
        )],
    );
    check(
        Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":\"2\"}]}"),
        &[(Some(1), "cells[0].rate: must be a number, found `\"2\"`")],
    );
    check(
        Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rat\":2}]}"),
        &[
            (Some(1), "cells[0].rat: unknown field"),
            (Some(1), "cells[0].rate: is missing"),
        ],
    );
    check(
        Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":2,\"rate\":3}]}"),
        &[(Some(1), "cells[0].rate: appears twice in this cell")],
    );
    check(
        Json(b"{\"cells\":[{\"m\":0,\"n\":3,\"rate\":2}]}"),
        &[
            (Some(1), "cells[0].m: cells are counted from 1"),
            (
                Some(1),
                "cells[0].n: 3 is outside the field, which is 2 cells across",
            ),
        ],
    );
    check(
        Json(b"{\"cells\":[\n{\"m\":2,\"n\":1,\"rate\":2},\n{\"m\":2,\"n\":1,\"rate\":3}\n]}"),
        &[(
            Some(3),
            "cells[1]: cell (2, 1) is repeated: it was first given at cells[0] on line 2",
        )],
    );
    check(
        Json(b"{\"cells\":[{\"m\":1,\"n\":1,\"rate\":-0.5}]}"),
        &[(Some(1), "cells[0].rate: must not be negative, found -0.5")],
    );
}
