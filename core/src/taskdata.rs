//! The ISO 11783-10 TaskData vocabulary: the element and attribute names, the files and
//! the DDIs that both the reader of prescriptions ([`crate::prescription::isoxml`]) and
//! the writer of as-applied records ([`crate::as_applied`]) use, so that the two name
//! one thing alike. The standard names attributes by letter; each constant says what its
//! letter means.

/// Where a zipped TaskData keeps its document.
pub const TASKDATA_PATH: &str = "TASKDATA/TASKDATA.XML";
/// The document's name, also at a zip's root.
pub const TASKDATA_XML: &str = "TASKDATA.XML";

/// The root element, `ISO11783_TaskData`.
pub mod root {
    /// The element.
    pub const TAG: &str = "ISO11783_TaskData";
    /// The standard's major version (3 or 4).
    pub const VERSION_MAJOR: &str = "VersionMajor";
    /// The standard's minor version.
    pub const VERSION_MINOR: &str = "VersionMinor";
    /// The farm software that wrote the file.
    pub const MANUFACTURER: &str = "ManagementSoftwareManufacturer";
    /// Its version.
    pub const SOFTWARE_VERSION: &str = "ManagementSoftwareVersion";
    /// Who wrote it: 1 farm software, 2 the machine.
    pub const TRANSFER_ORIGIN: &str = "DataTransferOrigin";
}

/// A task, `TSK`.
pub mod task {
    /// The element.
    pub const TAG: &str = "TSK";
    /// Its id (`TSK1`).
    pub const ID: &str = "A";
    /// Its name.
    pub const DESIGNATOR: &str = "B";
    /// The partfield it is on.
    pub const PARTFIELD: &str = "E";
    /// Its status (4: completed).
    pub const STATUS: &str = "G";
    /// The code of the zone of centres in no other zone.
    pub const DEFAULT_ZONE: &str = "H";
    /// The code of the zone of centres outside the field.
    pub const OUT_OF_FIELD_ZONE: &str = "J";
}

/// A treatment zone, `TZN`.
pub mod zone {
    /// The element.
    pub const TAG: &str = "TZN";
    /// Its code, 0 to 254, which a type 1 grid names a cell.
    pub const CODE: &str = "A";
}

/// A process-data variable of a zone, `PDV`.
pub mod variable {
    /// The element.
    pub const TAG: &str = "PDV";
    /// Its DDI, four hexadecimal digits.
    pub const DDI: &str = "A";
    /// Its value, in the DDI's unit.
    pub const VALUE: &str = "B";
    /// The value presentation it refers to.
    pub const PRESENTATION: &str = "E";
}

/// A grid of cells over the field, `GRD`.
pub mod grid {
    /// The element.
    pub const TAG: &str = "GRD";
    /// The latitude of its south edge, degrees.
    pub const MIN_NORTH: &str = "A";
    /// The longitude of its west edge, degrees.
    pub const MIN_EAST: &str = "B";
    /// A cell's height, degrees of latitude.
    pub const CELL_NORTH: &str = "C";
    /// A cell's width, degrees of longitude.
    pub const CELL_EAST: &str = "D";
    /// How many columns.
    pub const COLUMNS: &str = "E";
    /// How many rows.
    pub const ROWS: &str = "F";
    /// Its binary file, without `.bin`.
    pub const FILE: &str = "G";
    /// The binary file's length, bytes.
    pub const FILE_LENGTH: &str = "H";
    /// 1: a zone code a cell; 2: a value a cell for each variable of one zone.
    pub const TYPE: &str = "I";
    /// For type 2, the zone whose variables the cells hold.
    pub const ZONE: &str = "J";
}

/// A polygon, `PLN`.
pub mod polygon {
    /// The element.
    pub const TAG: &str = "PLN";
    /// Its type (1: partfield boundary, 2: treatment zone).
    pub const TYPE: &str = "A";
}

/// A line string of a polygon, `LSG`.
pub mod line_string {
    /// The element.
    pub const TAG: &str = "LSG";
    /// Its type (1: a polygon's exterior).
    pub const TYPE: &str = "A";
}

/// A point, `PNT`.
pub mod point {
    /// The element.
    pub const TAG: &str = "PNT";
    /// Its type (2: other).
    pub const TYPE: &str = "A";
    /// Its latitude, degrees.
    pub const NORTH: &str = "C";
    /// Its longitude, degrees.
    pub const EAST: &str = "D";
}

/// A partfield, `PFD`.
pub mod partfield {
    /// The element.
    pub const TAG: &str = "PFD";
    /// Its id.
    pub const ID: &str = "A";
    /// Its name.
    pub const DESIGNATOR: &str = "C";
    /// Its area, m².
    pub const AREA: &str = "D";
}

/// A product, `PDT`.
pub mod product {
    /// The element.
    pub const TAG: &str = "PDT";
    /// Its id.
    pub const ID: &str = "A";
    /// Its name.
    pub const DESIGNATOR: &str = "B";
}

/// A device, `DVC`.
pub mod device {
    /// The element.
    pub const TAG: &str = "DVC";
    /// Its id.
    pub const ID: &str = "A";
    /// Its name.
    pub const DESIGNATOR: &str = "B";
    /// Its ISO 11783 NAME, hexadecimal.
    pub const CLIENT_NAME: &str = "D";
    /// Its structure label, hexadecimal.
    pub const STRUCTURE_LABEL: &str = "F";
    /// Its localisation label, hexadecimal.
    pub const LOCALIZATION_LABEL: &str = "G";
}

/// A device element, `DET`.
pub mod device_element {
    /// The element.
    pub const TAG: &str = "DET";
    /// Its id.
    pub const ID: &str = "A";
    /// Its object id.
    pub const OBJECT_ID: &str = "B";
    /// Its type (1: device).
    pub const TYPE: &str = "C";
    /// Its name.
    pub const DESIGNATOR: &str = "D";
    /// Its number.
    pub const NUMBER: &str = "E";
    /// Its parent's object id (0: none).
    pub const PARENT: &str = "F";
}

/// A time log of a task, `TLG`, and the header of its binary file.
pub mod time_log {
    /// The element.
    pub const TAG: &str = "TLG";
    /// Its files' name, without `.xml` and `.bin`.
    pub const FILE: &str = "A";
    /// Its type (1: binary).
    pub const TYPE: &str = "C";
    /// The header's time element, `TIM`.
    pub const TIME: &str = "TIM";
    /// The time's start (empty in a header: each record has its own).
    pub const TIME_START: &str = "A";
    /// The time's type (4: effective).
    pub const TIME_TYPE: &str = "D";
    /// The header's position element, `PTN`.
    pub const POSITION: &str = "PTN";
    /// The position's north, east and status (empty in a header: in each record).
    pub const POSITION_FIELDS: [&str; 3] = ["A", "B", "D"];
    /// A logged value, `DLV`.
    pub const VALUE: &str = "DLV";
    /// A logged value's DDI.
    pub const VALUE_DDI: &str = "A";
    /// A logged value's value (empty in a header: in each record).
    pub const VALUE_VALUE: &str = "B";
    /// The device element a logged value is of.
    pub const VALUE_ELEMENT: &str = "C";
}

/// The data dictionary identifiers (ISO 11783-11) read or written. Each says its unit
/// and, where it is not 1, its resolution: the unit of the whole number a file holds.
pub mod ddi {
    /// Setpoint volume per area, mm³/m², resolution 0.01.
    pub const SETPOINT_VOLUME_PER_AREA: u16 = 1;
    /// Actual volume per area, mm³/m², resolution 0.01.
    pub const ACTUAL_VOLUME_PER_AREA: u16 = 2;
    /// Setpoint mass per area, mg/m².
    pub const SETPOINT_MASS_PER_AREA: u16 = 6;
    /// Actual mass per area, mg/m².
    pub const ACTUAL_MASS_PER_AREA: u16 = 7;
    /// Setpoint count per area, /m², resolution 0.001.
    pub const SETPOINT_COUNT_PER_AREA: u16 = 11;
    /// Application total volume, L.
    pub const TOTAL_VOLUME: u16 = 80;
    /// Application total mass, kg.
    pub const TOTAL_MASS: u16 = 81;
    /// Total area, m².
    pub const TOTAL_AREA: u16 = 116;
    /// Prescription control state: 1 where the rate was the prescription's.
    pub const PRESCRIPTION_CONTROL_STATE: u16 = 158;

    /// A DDI as an attribute writes it: four hexadecimal digits (`0006`).
    pub fn hex(ddi: u16) -> String {
        format!("{ddi:04X}")
    }

    /// A DDI as an attribute holds it, if it is one.
    pub fn parse(text: &str) -> Option<u16> {
        u16::from_str_radix(text.trim(), 16).ok()
    }
}

/// What a rate per hectare is of, as the TaskData written for it says: the DDIs of its
/// setpoint, its actual rate and its total, and its scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Mass (kg/ha, `kg N/ha`): DDIs 6 and 7 in mg/m², the total in DDI 81, kg.
    Mass,
    /// Volume (l/ha, L/ha): DDIs 1 and 2 in 0.01 mm³/m², the total in DDI 80, litres.
    Volume,
}

impl Quantity {
    /// What a prescription's `unit` is of: volume where the unit per hectare or acre is
    /// litres or US gallons (`l/ha`, `L/ha`, `litres/ha`, `gal/ac`), mass otherwise, as
    /// TaskData has always been written.
    pub fn of_unit(unit: &str) -> Quantity {
        let per = unit.rsplit_once('/').map_or(unit, |(per, _)| per);
        match per.trim().to_ascii_lowercase().as_str() {
            "l" | "litre" | "litres" | "liter" | "liters" | "gal" => Quantity::Volume,
            _ => Quantity::Mass,
        }
    }

    /// The DDI of the rate the controller was set to.
    pub fn setpoint_ddi(self) -> u16 {
        match self {
            Quantity::Mass => ddi::SETPOINT_MASS_PER_AREA,
            Quantity::Volume => ddi::SETPOINT_VOLUME_PER_AREA,
        }
    }

    /// The DDI of the rate measured on the implement.
    pub fn actual_ddi(self) -> u16 {
        match self {
            Quantity::Mass => ddi::ACTUAL_MASS_PER_AREA,
            Quantity::Volume => ddi::ACTUAL_VOLUME_PER_AREA,
        }
    }

    /// The DDI of the running total of product, in whole kg or litres.
    pub fn total_ddi(self) -> u16 {
        match self {
            Quantity::Mass => ddi::TOTAL_MASS,
            Quantity::Volume => ddi::TOTAL_VOLUME,
        }
    }

    /// How many of the rate DDIs' whole units one unit per hectare is: 1 kg/ha is
    /// 10^6 mg over 10^4 m², 100 mg/m²; 1 l/ha is 10^6 mm³ over 10^4 m², 100 mm³/m²,
    /// which DDIs 1 and 2 count in hundredths.
    pub fn per_unit_per_ha(self) -> f64 {
        match self {
            Quantity::Mass => 100.0,
            Quantity::Volume => 10_000.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Quantity, ddi};

    #[test]
    fn litres_per_hectare_are_volume_and_kilograms_mass() {
        for unit in ["l/ha", "L/ha", " litres /ha", "Liters/ha", "gal/ac"] {
            assert_eq!(Quantity::of_unit(unit), Quantity::Volume, "{unit}");
        }
        for unit in ["kg/ha", "kg N/ha", "KG/HA"] {
            assert_eq!(Quantity::of_unit(unit), Quantity::Mass, "{unit}");
        }
        assert_eq!(Quantity::Volume.actual_ddi(), ddi::ACTUAL_VOLUME_PER_AREA);
        assert_eq!(Quantity::Mass.actual_ddi(), ddi::ACTUAL_MASS_PER_AREA);
    }

    #[test]
    fn ddis_are_written_and_read_as_four_hexadecimal_digits() {
        assert_eq!(ddi::hex(ddi::SETPOINT_MASS_PER_AREA), "0006");
        assert_eq!(ddi::hex(ddi::PRESCRIPTION_CONTROL_STATE), "009E");
        assert_eq!(ddi::parse(" 000B "), Some(ddi::SETPOINT_COUNT_PER_AREA));
        assert_eq!(ddi::parse("x"), None);
    }
}
