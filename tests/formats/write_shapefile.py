"""Writes a zipped Shapefile with pyshp, an independent writer, for the format tests.

Reads one JSON object on standard input:
  {"out": "zones.zip", "folder": "zones/", "name": "zones", "prj": "<WKT>" or null,
   "fields": [["Tgt_Rate", "N", 10, 2], ...],
   "records": [{"rings": [[[x, y], ...], ...], "values": [150.0, ...]}, ...]}
Each record's first ring is its outer ring and the others its holes, as GeoJSON has
them; pyshp writes them as given.
"""
import io
import json
import sys
import zipfile

import shapefile

spec = json.load(sys.stdin)
shp, shx, dbf = io.BytesIO(), io.BytesIO(), io.BytesIO()
writer = shapefile.Writer(shp=shp, shx=shx, dbf=dbf, shapeType=shapefile.POLYGON)
for name, kind, size, decimal in spec["fields"]:
    writer.field(name, kind, size=size, decimal=decimal)
for record in spec["records"]:
    writer.poly(record["rings"])
    writer.record(*record["values"])
writer.close()
with zipfile.ZipFile(spec["out"], "w", zipfile.ZIP_DEFLATED) as out:
    base = spec.get("folder", "") + spec["name"]
    out.writestr(base + ".shp", shp.getvalue())
    out.writestr(base + ".shx", shx.getvalue())
    out.writestr(base + ".dbf", dbf.getvalue())
    if spec.get("prj"):
        out.writestr(base + ".prj", spec["prj"])
