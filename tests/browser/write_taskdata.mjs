// Writes ISO 11783-10 TaskData with the npm isoxml package, an independent writer, for
// the format tests. Reads one JSON object on standard input:
//   {"out": "task.zip", "ddi": "0006", "zones": <GeoJSON FeatureCollection, property rate>,
//    "outOfField": 0}
// and writes a zip of TASKDATA/TASKDATA.XML (version 4) and its type-2 grid, made by the
// package from the zones.
import { readFileSync, writeFileSync } from "node:fs";
import { ISOXMLManager, TAGS, TaskTaskStatusEnum } from "isoxml";

const spec = JSON.parse(readFileSync(0, "utf-8"));
const manager = new ISOXMLManager({ version: 4 });
const task = manager.createEntityFromAttributes(TAGS.Task, { TaskStatus: TaskTaskStatusEnum.Planned, TaskDesignator: "Urea" });
const variable = manager.createEntityFromAttributes(TAGS.ProcessDataVariable, { ProcessDataDDI: spec.ddi, ProcessDataValue: 0 });
task.addGridFromGeoJSON(spec.zones, [variable], ["rate"], undefined, undefined, [spec.outOfField ?? 0]);
manager.registerEntity(task);
manager.rootElement.attributes.Task = [task];
writeFileSync(spec.out, await manager.saveISOXML());
