// Reads ISO 11783-10 TaskData with the npm isoxml package, an independent reader, for
// the format tests: prints the task's partfield, grid, time-log records and the last
// record's running totals (DDI 81 kg, DDI 116 m²), the setpoint rates (DDI 6) and the
// prescription control states (DDI 158) of the records, each logged value as the
// package's data dictionary knows it (DDI, name, unit, scale), every record's values by
// DDI (a value a record does not hold is absent from it), and the package's warnings.
import { readFileSync } from "node:fs";
import { ISOXMLManager } from "isoxml";

const manager = new ISOXMLManager();
await manager.parseISOXMLFile(new Uint8Array(readFileSync(process.argv[2])), "application/zip");
const task = manager.rootElement.attributes.Task[0];
const partfield = manager.rootElement.attributes.Partfield?.[0];
const timeLog = task.attributes.TimeLog?.[0];
const parsed = timeLog?.parseBinaryFile();
const last = parsed?.timeLogs.at(-1)?.values ?? {};
const grid = task.attributes.Grid?.[0];
console.log(JSON.stringify({
  version: manager.options.version,
  status: task.attributes.TaskStatus,
  partfield: partfield?.attributes.PartfieldDesignator,
  boundary_points: partfield?.attributes.PolygonnonTreatmentZoneonly?.[0]?.attributes.LineString?.[0]?.attributes.Point?.length,
  grid: grid ? { columns: grid.attributes.GridMaximumColumn, rows: grid.attributes.GridMaximumRow, type: grid.attributes.GridType } : null,
  records: parsed?.timeLogs.length ?? 0,
  total_kg: last["0051_DET1"],
  total_m2: last["0074_DET1"],
  rates: [...new Set((parsed?.timeLogs ?? []).map((r) => r.values["0006_DET1"]))].sort((a, b) => a - b),
  control_states: (parsed?.timeLogs ?? []).map((r) => r.values["009E_DET1"]),
  logged: (parsed?.valuesInfo ?? []).map((v) => ({ ddi: v.DDIString, name: v.DDEntityName, unit: v.unit, scale: v.scale })),
  values: (parsed?.timeLogs ?? []).map((r) =>
    Object.fromEntries(Object.entries(r.values).map(([key, value]) => [key.split("_")[0], value]))),
  warnings: manager.getWarnings(),
}));
