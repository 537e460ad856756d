//! The as-applied record in the formats farm software takes back (formats.md): a zipped
//! Shapefile polygon layer in WGS84, one polygon a stay. Pure: the stays and the ground
//! each covered in, the file's bytes out.

use crate::archive::zip_files;
use crate::grid::LatLon;
use crate::job::Stay;
use shapefile::dbase::{self, FieldValue, TableWriterBuilder};
use shapefile::{Point, Polygon, PolygonRing};
use std::io::Cursor;

/// The `.prj` of WGS84 longitude/latitude, as ESRI writes it.
pub const WGS84_PRJ: &str = r#"GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]]"#;

/// The record's attributes, in the `.dbf`'s order: name, width, decimals.
const ATTRIBUTES: [(&str, u8, u8); 8] = [
    ("pass", 6, 0),
    ("m", 6, 0),
    ("n", 6, 0),
    ("rate", 12, 3),
    ("area_ha", 14, 6),
    ("amount_kg", 14, 4),
    ("from_m", 12, 3),
    ("to_m", 12, 3),
];

fn io_error(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// A zip of `name`.shp, .shx, .dbf and .prj: one polygon a stay, the ground it covered
/// (`corners`, counter-clockwise on the map), with its `pass`, `m`, `n`, `section` (when
/// `sectioned`), `rate`, `area_ha`, `amount_kg`, `from_m` and `to_m`.
pub fn shapefile_zip(
    name: &str,
    stays: &[(Stay, [LatLon; 4])],
    sectioned: bool,
) -> std::io::Result<Vec<u8>> {
    let (mut shp, mut shx, mut dbf) = (
        Cursor::new(Vec::new()),
        Cursor::new(Vec::new()),
        Cursor::new(Vec::new()),
    );
    {
        let mut table = TableWriterBuilder::new();
        let mut attributes: Vec<(&str, u8, u8)> = ATTRIBUTES.to_vec();
        if sectioned {
            attributes.insert(3, ("section", 4, 0));
        }
        for &(field, width, decimals) in &attributes {
            let field = field.try_into().map_err(io_error)?;
            table = table.add_numeric_field(field, width, decimals);
        }
        let mut writer = shapefile::Writer::new(
            shapefile::ShapeWriter::with_shx(&mut shp, &mut shx),
            table.build_with_dest(&mut dbf),
        );
        for (stay, corners) in stays {
            // An outer ring runs clockwise in a Shapefile, closed on its first point.
            let mut ring: Vec<Point> = corners
                .iter()
                .rev()
                .map(|c| Point { x: c.lon, y: c.lat })
                .collect();
            ring.push(ring[0]);
            let polygon = Polygon::new(PolygonRing::Outer(ring));
            let mut record = dbase::Record::default();
            let mut put = |field: &str, value: f64| {
                record.insert(field.to_string(), FieldValue::Numeric(Some(value)));
            };
            put("pass", f64::from(stay.pass));
            put("m", f64::from(stay.m));
            put("n", f64::from(stay.n));
            if sectioned {
                put("section", stay.section.map_or(-1.0, f64::from));
            }
            put("rate", stay.rate);
            put("area_ha", stay.area_ha);
            put("amount_kg", stay.amount_kg);
            put("from_m", stay.from_m);
            put("to_m", stay.to_m);
            writer
                .write_shape_and_record(&polygon, &record)
                .map_err(io_error)?;
        }
    }
    zip_files(&[
        (format!("{name}.shp"), shp.into_inner()),
        (format!("{name}.shx"), shx.into_inner()),
        (format!("{name}.dbf"), dbf.into_inner()),
        (format!("{name}.prj"), WGS84_PRJ.as_bytes().to_vec()),
    ])
}
