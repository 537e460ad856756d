"""Reads a zipped Shapefile with pyshp, an independent reader, for the format tests.

Prints one JSON object: the layer's attribute names, its record count, the sums of
area_ha and amount_kg, every record's rate, how many records are not commanded (`commanded` false), each
record's measured figures (`meas_kg`, `meas_rate`; null where blank, and no list at all
in a layer without them), its .prj and the bounding box of its shapes.
"""
import io
import json
import sys
import zipfile

import shapefile

with zipfile.ZipFile(sys.argv[1]) as z:
    names = z.namelist()
    part = lambda ext: io.BytesIO(z.read(next(n for n in names if n.lower().endswith(ext))))
    prj = z.read(next(n for n in names if n.lower().endswith(".prj"))).decode()
    reader = shapefile.Reader(shp=part(".shp"), shx=part(".shx"), dbf=part(".dbf"))
    fields = [f[0] for f in reader.fields[1:]]
    records = reader.shapeRecords()
    print(json.dumps({
        "fields": fields,
        "records": len(records),
        "shape_types": sorted({r.shape.shapeTypeName for r in records}),
        "area_ha": sum(r.record["area_ha"] for r in records),
        "amount_kg": sum(r.record["amount_kg"] for r in records),
        "rates": [r.record["rate"] for r in records],
        "sections": sorted({r.record["section"] for r in records}) if "section" in fields else None,
        "not_commanded": sum(1 for r in records if r.record["commanded"] is False) if "commanded" in fields else None,
        "measured": [[r.record["meas_kg"], r.record["meas_rate"]] for r in records] if "meas_kg" in fields else None,
        "prj": prj,
        "bbox": list(reader.bbox),
    }))
