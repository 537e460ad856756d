//! Reading an upload in any of its formats: [`UploadFormat`] from the media type, then
//! [`read`], which answers the checked [`Prescription`] with where its rates came from, or
//! a [`ReadError`] a caller can match on. The server's upload is this and storing.

use super::Prescription;
use super::shapefile::parse_shapefile_zip;
use super::{geojson, isoxml, parse_csv, parse_json};
use crate::archive::{self, ArchiveError};
use crate::grid::{FieldGrid, Origin};
use crate::taskdata::{TASKDATA_PATH, TASKDATA_XML};
use crate::validate::BadLines;
use serde::Serialize;

/// The format of a prescription upload (docs/api.md), as its media type names it and as
/// a stored version records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UploadFormat {
    /// `text/csv`: a header `m,n,rate`, then one cell a line.
    Csv,
    /// `application/json`: the upload form a download answers.
    Json,
    /// `application/geo+json`: polygons with a numeric `rate`.
    GeoJson,
    /// `application/zip`: a zipped ESRI Shapefile, or zipped TaskData (see
    /// [`UploadFormat::of_zip`]).
    Shapefile,
    /// ISO 11783-10 TaskData: `application/xml` for a `TASKDATA.XML` alone, or a zip.
    IsoXml,
}

impl UploadFormat {
    /// The media types an upload may have, as a refusal lists them.
    pub const MEDIA_TYPES: &'static str = "text/csv, application/json, application/geo+json, \
         application/zip (a Shapefile or ISOXML TaskData) or application/xml (a TASKDATA.XML)";

    /// The format of an upload of `media_type` (lower case, without parameters); `None`
    /// for a media type no format has. A zip is taken for a Shapefile until its entries
    /// are seen: [`read`] reads one holding `TASKDATA.XML` as TaskData and says so.
    pub fn from_media_type(media_type: &str) -> Option<UploadFormat> {
        match media_type {
            "text/csv" => Some(UploadFormat::Csv),
            "application/json" => Some(UploadFormat::Json),
            "application/geo+json" => Some(UploadFormat::GeoJson),
            "application/zip" | "application/x-zip-compressed" => Some(UploadFormat::Shapefile),
            "application/xml" | "text/xml" => Some(UploadFormat::IsoXml),
            _ => None,
        }
    }

    /// What a zip in this format is once its entries are seen: TaskData when it holds
    /// `TASKDATA/TASKDATA.XML` or `TASKDATA.XML`, else itself.
    pub fn of_zip(self, bytes: &[u8]) -> UploadFormat {
        let taskdata = archive::holds(bytes, TASKDATA_PATH) || archive::holds(bytes, TASKDATA_XML);
        match self {
            UploadFormat::Shapefile if taskdata => UploadFormat::IsoXml,
            other => other,
        }
    }

    /// The name a stored version records (the `source_format` of the API's answer):
    /// `csv`, `json`, `geojson`, `shapefile` or `isoxml`.
    pub fn as_stored(self) -> &'static str {
        match self {
            UploadFormat::Csv => "csv",
            UploadFormat::Json => "json",
            UploadFormat::GeoJson => "geojson",
            UploadFormat::Shapefile => "shapefile",
            UploadFormat::IsoXml => "isoxml",
        }
    }

    /// Whether its rates are placed on the field through the field's origin, so that a
    /// field with none cannot take it: every format of polygons or of positions on Earth.
    pub fn needs_origin(self) -> bool {
        match self {
            UploadFormat::Csv | UploadFormat::Json => false,
            UploadFormat::GeoJson | UploadFormat::Shapefile | UploadFormat::IsoXml => true,
        }
    }
}

/// What the request says beside the document, for the formats that need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Asked<'a> {
    /// The rates' unit, for formats that carry none (CSV, GeoJSON, Shapefile).
    pub unit: &'a str,
    /// The rate of cells the upload leaves out, for the same formats.
    pub default_rate: f64,
    /// The Shapefile attribute holding the rate, when named.
    pub rate_field: Option<&'a str>,
    /// The TaskData task to read (`TSK1`), when named.
    pub task: Option<&'a str>,
    /// The highest rate accepted (`f64::INFINITY` for no ceiling).
    pub max_rate: f64,
}

/// Where an upload's rates came from, as the answer says it: for the farm-software
/// formats (Shapefile, TaskData).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "schema", schemars(rename = "PrescriptionSource"))]
pub struct Source {
    /// `shapefile` or `isoxml`.
    pub format: String,
    /// The layer (the `.shp`'s path in the zip), or the task and what of it was read.
    pub layer: String,
    /// The attribute the rates were read from (`Tgt_Rate`, `DDI 6`).
    pub attribute: String,
    /// The coordinates the layer was in (`WGS84 longitude/latitude`, `UTM zone 33N`).
    pub coordinates: String,
    /// The rates' unit.
    pub unit: String,
    /// How many cells more than one polygon held (the later record's rate was taken).
    pub overlapping_cells: usize,
}

/// An upload, read.
#[derive(Debug, Clone)]
pub struct Read {
    /// The format it was read as (a zip's once opened).
    pub format: UploadFormat,
    /// The rates on the field's grid.
    pub prescription: Prescription,
    /// Where they came from, for the farm-software formats.
    pub source: Option<Source>,
}

/// Why an upload was not read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    /// Its format places rates through the field's origin, and the field has none (the
    /// API's 409).
    #[error("a {} upload needs a field with an origin", .0.as_stored())]
    NoOrigin(UploadFormat),
    /// It unpacks to more than the archive limit, or its XML is too large (the API's 413).
    #[error("{0}")]
    TooLarge(String),
    /// Everything wrong with it, each with where (the API's 422).
    #[error("{0}")]
    Bad(BadLines),
}

impl From<ArchiveError> for ReadError {
    fn from(e: ArchiveError) -> Self {
        match e {
            ArchiveError::TooLarge(m) => ReadError::TooLarge(m),
            ArchiveError::Bad(m) => ReadError::Bad(BadLines::whole_file(m)),
        }
    }
}

impl From<BadLines> for ReadError {
    fn from(e: BadLines) -> Self {
        ReadError::Bad(e)
    }
}

/// Reads an upload in `format` for `grid`, placed on Earth by `origin` for the formats
/// that need one, with what the request `asked`; every rate at most `asked.max_rate`.
/// A zip is read as TaskData when it holds it (see [`UploadFormat::of_zip`]).
pub fn read(
    format: UploadFormat,
    grid: &FieldGrid,
    origin: Option<&Origin>,
    bytes: &[u8],
    asked: &Asked,
) -> Result<Read, ReadError> {
    let format = format.of_zip(bytes);
    let Asked {
        unit,
        default_rate,
        rate_field,
        task,
        max_rate,
    } = *asked;
    let listed = |prescription| Read {
        format,
        prescription,
        source: None,
    };
    let placed = || origin.ok_or(ReadError::NoOrigin(format));
    match format {
        UploadFormat::Csv => Ok(listed(parse_csv(
            grid,
            bytes,
            unit,
            default_rate,
            max_rate,
        )?)),
        UploadFormat::Json => Ok(listed(parse_json(grid, bytes, max_rate)?)),
        UploadFormat::GeoJson => {
            let origin = placed()?;
            let prescription =
                geojson::parse_geojson(grid, origin, bytes, unit, default_rate, max_rate)?;
            Ok(listed(prescription))
        }
        UploadFormat::Shapefile => {
            let origin = placed()?;
            parse_shapefile_zip(
                grid,
                origin,
                bytes,
                rate_field,
                unit,
                default_rate,
                max_rate,
            )
        }
        UploadFormat::IsoXml => {
            let zipped = bytes.starts_with(b"PK");
            isoxml::parse_taskdata(grid, placed()?, bytes, zipped, task, max_rate)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{MAX, grid};
    use super::*;
    use crate::archive::zip_files;

    fn asked() -> Asked<'static> {
        Asked {
            unit: "kg/ha",
            default_rate: 0.0,
            rate_field: None,
            task: None,
            max_rate: MAX,
        }
    }

    #[test]
    fn each_media_type_names_the_format_stored_as_before() {
        let cases = [
            ("text/csv", Some("csv")),
            ("application/json", Some("json")),
            ("application/geo+json", Some("geojson")),
            ("application/zip", Some("shapefile")),
            ("application/x-zip-compressed", Some("shapefile")),
            ("application/xml", Some("isoxml")),
            ("text/xml", Some("isoxml")),
            ("text/plain", None),
            ("", None),
        ];
        for (media_type, stored) in cases {
            let format = UploadFormat::from_media_type(media_type);
            assert_eq!(format.map(UploadFormat::as_stored), stored, "{media_type}");
        }
    }

    #[test]
    fn a_zip_holding_taskdata_is_read_as_taskdata() {
        let taskdata =
            zip_files(&[("TASKDATA/TASKDATA.XML".into(), b"<x/>".to_vec())]).expect("zip");
        let shapes = zip_files(&[("zones.shp".into(), Vec::new())]).expect("zip");
        let zip = UploadFormat::Shapefile;
        assert_eq!(zip.of_zip(&taskdata), UploadFormat::IsoXml);
        assert_eq!(zip.of_zip(&shapes), UploadFormat::Shapefile);
        assert_eq!(UploadFormat::Csv.of_zip(&taskdata), UploadFormat::Csv);
    }

    #[test]
    fn a_placed_format_needs_an_origin_and_a_listed_one_does_not() {
        let g = grid(3, 2);
        for format in [
            UploadFormat::GeoJson,
            UploadFormat::Shapefile,
            UploadFormat::IsoXml,
        ] {
            assert!(format.needs_origin());
            let err = read(format, &g, None, b"{}", &asked()).expect_err("no origin");
            assert_eq!(err, ReadError::NoOrigin(format));
        }
        let read_csv = read(UploadFormat::Csv, &g, None, b"m,n,rate\n1,1,5\n", &asked())
            .expect("a CSV needs no origin");
        assert_eq!(
            (read_csv.format, read_csv.source),
            (UploadFormat::Csv, None)
        );
        let read_json = read(UploadFormat::Json, &g, None, br#"{"cells":[]}"#, &asked())
            .expect("nor does JSON");
        assert_eq!(read_json.format, UploadFormat::Json);
    }
}
