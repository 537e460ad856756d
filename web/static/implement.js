// The implement page's meter: a catch test's product in kg or litres, and its pulses
// counted from a connected bridge ("Start counting", "Stop").
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const form = document.getElementById("catch-test");
  if (!form) return;
  const data = wg.pageData();
  const amount = form.querySelector('input[name="kg"]');
  const unit = document.getElementById("catch-unit");
  // The product goes as `kg` or as `litres`, whichever the select says.
  const named = () => { amount.name = unit.value; };
  unit.addEventListener("change", named);
  named();

  const device = document.getElementById("catch-device");
  const start = document.getElementById("catch-start");
  const stop = document.getElementById("catch-stop");
  const counted = document.getElementById("catch-counted");
  const pulses = form.querySelector('input[name="pulses"]');
  let from = null;
  let timer = null;

  // The meter's count now, with the bridge boot it belongs to (counts start again with
  // a new boot).
  async function read() {
    const result = await wg.api("GET", `/api/v1/devices/${device.value}/counts`);
    if (!result.ok) throw new Error(wg.errorOf(result).message);
    const count = result.data.counts[data.meter_sensor];
    if (count === undefined) {
      throw new Error(wg.t("imp-js-no-counts", { sensor: String(data.meter_sensor) }));
    }
    return { boot: result.data.boot, count };
  }
  // Counts are unsigned 32-bit and wrap.
  const since = (now) => (now.count - from.count + 2 ** 32) % 2 ** 32;
  const idle = () => {
    clearInterval(timer);
    timer = null;
    from = null;
    start.disabled = false;
    stop.disabled = true;
    device.disabled = false;
  };

  start.addEventListener("click", async () => {
    if (!device.value) { wg.refusal(start, wg.t("imp-js-no-device")); return; }
    try { from = await read(); } catch (e) { wg.refusal(start, e.message); return; }
    start.disabled = true;
    stop.disabled = false;
    device.disabled = true;
    counted.textContent = wg.t("imp-js-counting", { pulses: "0" });
    timer = setInterval(async () => {
      try {
        const now = await read();
        if (from && now.boot === from.boot) counted.textContent = wg.t("imp-js-counting", { pulses: String(since(now)) });
      } catch { /* the next read, or Stop, says what is wrong */ }
    }, 1000);
  });

  stop.addEventListener("click", async () => {
    let now;
    try { now = await read(); } catch (e) { wg.refusal(stop, e.message); return; }
    if (now.boot !== from.boot) {
      idle();
      wg.refusal(start, wg.t("imp-js-restarted"));
      return;
    }
    const n = since(now);
    idle();
    pulses.value = String(n);
    counted.textContent = wg.t("imp-js-counted", { pulses: String(n) });
    amount.focus();
  });
});
