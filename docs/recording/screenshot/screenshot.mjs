#!/usr/bin/env node
// Screenshot of an MCAP recording opened in a real MCAP viewer, headless.
//
//   node screenshot.mjs FILE.mcap OUT.png [--layout layout.json] [--seek SECONDS]
//                       [--size 1600x900] [--settle SECONDS] [--timeout SECONDS]
//                       [--no-sidebar] [--time-format tod|sec] [--chromium /usr/bin/chromium]
//
// The viewer is the Foxglove Studio 1.48.0 web app (MPL-2.0; the code base that
// Lichtblick forked), from the prebuilt browser bundle that the npm package
// @foxglove/studio-base@1.48.0 ships, booted by viewer/boot.js. This script:
//   1. reads FILE.mcap's summary (start/end time) with @mcap/core,
//   2. serves the viewer, the bundle, the layout and the file on 127.0.0.1 (HTTP Range + CORS),
//   3. opens ?ds=remote-file&ds.url=<file>&layoutId=hhma&time=<start+seek> in Debian's
//      Chromium through playwright-core (no browser download), all other hosts blocked,
//   4. waits until the panels stop changing, saves OUT.png and prints what it did.
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress as zstdDecompress } from "fzstd";
import fs from "node:fs";
import fsp from "node:fs/promises";
import http from "node:http";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const HERE = path.dirname(fileURLToPath(import.meta.url));
const log = (...a) => console.log("[screenshot]", ...a);

function usage(msg) {
  if (msg) console.error("error: " + msg);
  console.error(
    "usage: node screenshot.mjs FILE.mcap OUT.png [--layout layout.json] [--seek SECONDS]\n" +
      "                          [--size WxH] [--settle SECONDS] [--timeout SECONDS] [--no-sidebar]\n" +
      "                          [--time-format tod|sec] [--chromium PATH]\n" +
      "  --seek    seconds after the recording's first message (default: its last message)\n" +
      "  --layout  Foxglove Studio layout JSON (default: layout.json beside this script)\n" +
      "  --size    viewport in CSS pixels (default 1600x900)\n" +
      "  --settle  seconds to wait at least once the app is up (default 6); then it waits\n" +
      "            until the page stops changing (3 equal screenshots 2 s apart)\n" +
      "  --timeout seconds to wait at most for that (default 300); then it shoots anyway\n" +
      "  --no-sidebar  start with the app's left sidebar (Data source, topics) closed\n" +
      "  --time-format how the app shows times: tod (time of day, default) or sec (seconds)",
  );
  process.exit(2);
}

function parseArgs(argv) {
  const opts = {
    layout: path.join(HERE, "layout.json"),
    seek: undefined,
    width: 1600,
    height: 900,
    settle: 6,
    timeout: 300,
    chromium: process.env.CHROMIUM ?? "/usr/bin/chromium",
    sidebar: true,
    timeFormat: "tod",
  };
  const pos = [];
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    const val = () => {
      if (i + 1 >= argv.length) usage(`${a} needs a value`);
      return argv[++i];
    };
    if (a === "--layout") opts.layout = val();
    else if (a === "--seek") opts.seek = Number(val());
    else if (a === "--settle") opts.settle = Number(val());
    else if (a === "--timeout") opts.timeout = Number(val());
    else if (a === "--chromium") opts.chromium = val();
    else if (a === "--no-sidebar") opts.sidebar = false;
    else if (a === "--time-format") opts.timeFormat = val();
    else if (a === "--size") {
      const m = /^(\d+)x(\d+)$/.exec(val());
      if (!m) usage("--size takes WxH, e.g. 1600x900");
      opts.width = Number(m[1]);
      opts.height = Number(m[2]);
    } else if (a === "-h" || a === "--help") usage();
    else if (a.startsWith("--")) usage(`unknown option ${a}`);
    else pos.push(a);
  }
  if (pos.length !== 2) usage("need FILE.mcap and OUT.png");
  if (opts.seek !== undefined && !Number.isFinite(opts.seek)) usage("--seek takes a number");
  if (!Number.isFinite(opts.settle)) usage("--settle takes a number");
  if (opts.timeFormat !== "tod" && opts.timeFormat !== "sec") usage("--time-format takes tod or sec");
  if (!Number.isFinite(opts.timeout)) usage("--timeout takes a number");
  [opts.mcap, opts.out] = pos.map((p) => path.resolve(p));
  opts.layout = path.resolve(opts.layout);
  return opts;
}

async function mcapSummary(file) {
  if (!fs.existsSync(file)) throw new Error(`${file}: no such file`);
  const fh = await fsp.open(file, "r");
  try {
    const { size } = await fh.stat();
    const readable = {
      size: async () => BigInt(size),
      read: async (offset, length) => {
        const buf = Buffer.alloc(Number(length));
        await fh.read(buf, 0, Number(length), Number(offset));
        return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
      },
    };
    let reader;
    try {
      reader = await McapIndexedReader.Initialize({ readable });
    } catch (e) {
      // No summary (a recording that was not closed cleanly, or written without one): the
      // viewer then streams the whole file, and so do we, to find its time range.
      log(`no MCAP summary/index (${e.message.replace(/ \[library=.*\]$/, "")}); scanning the whole file`);
      return await mcapScan(file, size);
    }
    let start = reader.statistics?.messageStartTime;
    let end = reader.statistics?.messageEndTime;
    if (start === undefined) {
      for (const c of reader.chunkIndexes) {
        if (start === undefined || c.messageStartTime < start) start = c.messageStartTime;
        if (end === undefined || c.messageEndTime > end) end = c.messageEndTime;
      }
    }
    if (start === undefined) throw new Error(`${file}: no statistics and no chunk index, cannot find its time range`);
    const topics = [...reader.channelsById.values()].map((ch) => {
      const schema = reader.schemasById.get(ch.schemaId);
      return `${ch.topic} (${schema?.name ?? "no schema"}, ${ch.messageEncoding})`;
    });
    return { start, end, size, topics, messageCount: reader.statistics?.messageCount };
  } finally {
    await fh.close();
  }
}

async function mcapScan(file, size) {
  const reader = new McapStreamReader({
    validateCrcs: false,
    decompressHandlers: { zstd: (data, decompressedSize) => zstdDecompress(data, new Uint8Array(Number(decompressedSize))) },
  });
  const schemas = new Map();
  const channels = new Map();
  let start, end;
  let messageCount = 0;
  let complete = true;
  try {
    for await (const chunk of fs.createReadStream(file)) {
      reader.append(new Uint8Array(chunk.buffer, chunk.byteOffset, chunk.byteLength));
      for (let rec; (rec = reader.nextRecord()) !== undefined; ) {
        if (rec.type === "Schema") schemas.set(rec.id, rec);
        else if (rec.type === "Channel") channels.set(rec.id, rec);
        else if (rec.type === "Message") {
          messageCount++;
          if (start === undefined || rec.logTime < start) start = rec.logTime;
          if (end === undefined || rec.logTime > end) end = rec.logTime;
        }
      }
    }
    complete = reader.done();
  } catch (e) {
    complete = false;
    log(`stopped reading at an error: ${e.message}`);
  }
  if (!complete) log("the file ends mid-record (truncated): using the messages before that");
  if (start === undefined) throw new Error(`${file}: no message found`);
  const topics = [...channels.values()].map(
    (ch) => `${ch.topic} (${schemas.get(ch.schemaId)?.name ?? "no schema"}, ${ch.messageEncoding})`,
  );
  return { start, end, size, topics, messageCount };
}

// Nanoseconds since the epoch (bigint) -> RFC 3339 with nanoseconds, as the app's `time` param takes.
function rfc3339(ns) {
  const sec = ns / 1_000_000_000n;
  const nsec = ns % 1_000_000_000n;
  const base = new Date(Number(sec) * 1000).toISOString().replace(/\.\d{3}Z$/, "");
  return `${base}.${nsec.toString().padStart(9, "0")}Z`;
}

const TYPES = {
  ".html": "text/html; charset=utf-8",
  ".js": "text/javascript; charset=utf-8",
  ".json": "application/json",
  ".wasm": "application/wasm",
  ".png": "image/png",
  ".ttf": "font/ttf",
  ".mcap": "application/octet-stream",
};

function startServer(routes) {
  const server = http.createServer(async (req, res) => {
    const url = new URL(req.url, "http://127.0.0.1");
    res.setHeader("Access-Control-Allow-Origin", "*");
    res.setHeader("Access-Control-Allow-Headers", "Range");
    res.setHeader("Access-Control-Expose-Headers", "Accept-Ranges, Content-Length, Content-Range");
    if (req.method === "OPTIONS") {
      res.writeHead(204).end();
      return;
    }
    const file = routes(decodeURIComponent(url.pathname));
    let st;
    try {
      st = file && (await fsp.stat(file));
    } catch {
      st = undefined;
    }
    if (!st || !st.isFile()) {
      res.writeHead(404, { "Content-Type": "text/plain" }).end("not found\n");
      return;
    }
    const headers = {
      "Content-Type": TYPES[path.extname(file)] ?? "application/octet-stream",
      "Accept-Ranges": "bytes",
      "Cache-Control": "no-store",
    };
    const range = /^bytes=(\d*)-(\d*)$/.exec(req.headers.range ?? "");
    let start = 0;
    let end = st.size - 1;
    let status = 200;
    if (range) {
      if (range[1] === "") {
        start = Math.max(0, st.size - Number(range[2]));
      } else {
        start = Number(range[1]);
        if (range[2] !== "") end = Math.min(end, Number(range[2]));
      }
      if (start > end || start >= st.size) {
        res.writeHead(416, { ...headers, "Content-Range": `bytes */${st.size}` }).end();
        return;
      }
      status = 206;
      headers["Content-Range"] = `bytes ${start}-${end}/${st.size}`;
    }
    headers["Content-Length"] = String(end - start + 1);
    res.writeHead(status, headers);
    if (req.method === "HEAD") {
      res.end();
      return;
    }
    fs.createReadStream(file, { start, end }).pipe(res);
  });
  return new Promise((resolve) => server.listen(0, "127.0.0.1", () => resolve(server)));
}

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  const t0 = Date.now();
  const studioAssets = path.join(HERE, "node_modules/@foxglove/studio-base/assets");
  const reactUmd = path.join(HERE, "node_modules/react/umd/react.production.min.js");
  const reactDomUmd = path.join(HERE, "node_modules/react-dom/umd/react-dom.production.min.js");
  for (const f of [studioAssets, reactUmd, reactDomUmd]) {
    if (!fs.existsSync(f)) throw new Error(`${f} is missing: run 'npm ci' in ${HERE}`);
  }
  if (!fs.existsSync(opts.chromium)) throw new Error(`${opts.chromium} is missing: apt-get install -y chromium`);
  JSON.parse(await fsp.readFile(opts.layout, "utf8")); // fail early on a broken layout

  const sum = await mcapSummary(opts.mcap);
  const durS = Number(sum.end - sum.start) / 1e9;
  const seekS = opts.seek ?? durS;
  const seekNs = sum.start + BigInt(Math.round(seekS * 1e9));
  log(`recording ${opts.mcap}: ${sum.size} bytes, ${sum.messageCount ?? "?"} messages, ` +
    `${rfc3339(sum.start)} .. ${rfc3339(sum.end)} (${durS.toFixed(3)} s)`);
  for (const t of sum.topics) log(`  topic ${t}`);

  const mcapName = path.basename(opts.mcap).replace(/[^A-Za-z0-9._-]/g, "_").replace(/(\.mcap)?$/i, ".mcap");
  const server = await startServer((p) => {
    if (p === "/" || p === "/index.html") return path.join(HERE, "viewer/index.html");
    if (p === "/boot.js") return path.join(HERE, "viewer/boot.js");
    if (p === "/layout.json") return opts.layout;
    if (p === "/vendor/react.production.min.js") return reactUmd;
    if (p === "/vendor/react-dom.production.min.js") return reactDomUmd;
    if (p === `/data/${mcapName}`) return opts.mcap;
    if (p.startsWith("/assets/")) {
      const f = path.join(studioAssets, path.normalize(p.slice("/assets/".length)));
      return f.startsWith(studioAssets + path.sep) ? f : undefined;
    }
    return undefined;
  });
  const origin = `http://127.0.0.1:${server.address().port}`;
  const fileUrl = `${origin}/data/${mcapName}`;
  const q = new URLSearchParams({ ds: "remote-file", "ds.url": fileUrl, layoutId: "hhma", time: rfc3339(seekNs) });
  // read by viewer/boot.js, not by the app
  if (!opts.sidebar) q.set("sidebar", "closed");
  if (opts.timeFormat === "sec") q.set("timeformat", "SEC");
  const pageUrl = `${origin}/?${q}`;
  log(`serving on ${origin}; layout ${opts.layout}`);
  log(`opening ${pageUrl}`);

  // playwright-core adds --headless itself (headless: true) and its own defaults, shown in the
  // call log on a failed launch.
  const args = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    // WebGL for the 3D panel, in software
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
  ];
  const userDataDir = await fsp.mkdtemp(path.join(os.tmpdir(), "hhma-shot-chromium-"));
  log(`chromium ${opts.chromium} --headless ${args.join(" ")} --user-data-dir=${userDataDir}`);
  let context;
  try {
    context = await chromium.launchPersistentContext(userDataDir, {
      executablePath: opts.chromium,
      headless: true,
      chromiumSandbox: false,
      args,
      viewport: { width: opts.width, height: opts.height },
      deviceScaleFactor: 1,
      colorScheme: "dark",
      timezoneId: "UTC",
      locale: "en-US",
    });
  } catch (e) {
    server.close();
    await fsp.rm(userDataDir, { recursive: true, force: true });
    throw e;
  }
  const blocked = new Set();
  const problems = [];
  let page;
  let done = false;
  try {
    await context.route("**/*", (route) => {
      const u = new URL(route.request().url());
      if (u.origin === origin || u.protocol === "data:" || u.protocol === "blob:") return route.continue();
      blocked.add(u.host || u.href.slice(0, 60));
      return route.abort("blockedbyclient");
    });
    page = context.pages()[0] ?? (await context.newPage());
    page.on("console", (m) => {
      const t = m.text();
      if (t.startsWith("[boot]")) log(`page: ${t}`);
      else if (m.type() === "error") problems.push(`console error: ${t.slice(0, 300)}`);
    });
    page.on("pageerror", (e) => problems.push(`page error: ${String(e).slice(0, 300)}`));

    await page.goto(pageUrl, { waitUntil: "load", timeout: 120_000 });
    await page.waitForFunction(() => window.__hhmaBoot === "rendered" || String(window.__hhmaBoot).startsWith("error"),
      undefined, { timeout: 120_000 });
    const boot = await page.evaluate(() => window.__hhmaBoot);
    if (boot !== "rendered") throw new Error(`viewer did not boot: ${boot}`);

    // The data is loaded once the playback bar shows a time and the 3D panel has its canvas.
    // The playback bar's clock is a text field (its value is not in innerText); the sidebar,
    // when open, shows the start and end as plain text.
    await page.waitForFunction(() => {
      const canvas = document.querySelector("canvas");
      const text = [document.body.innerText, ...[...document.querySelectorAll("input")].map((i) => i.value)].join("\n");
      return canvas !== null && /\d{4}-\d{2}-\d{2}|\d+:\d{2}:\d{2}|\d+\.\d{9}/.test(text);
    }, undefined, { timeout: 120_000, polling: 500 });
    const tUp = Date.now();
    log(`app up after ${((tUp - t0) / 1000).toFixed(1)} s; waiting for the panels to stop changing ` +
      `(at least ${opts.settle} s, at most ${opts.timeout} s)`);
    // The panels keep drawing while the app preloads the recording in blocks (the Map panel's
    // tracks grow block by block), which can take a while on a busy machine: wait until the
    // page looks the same in STABLE_SHOTS screenshots in a row.
    const STABLE_SHOTS = 3;
    const INTERVAL_MS = 2000;
    let prev;
    let same = 0;
    let stable = false;
    await page.waitForTimeout(opts.settle * 1000);
    while ((Date.now() - tUp) / 1000 < opts.timeout) {
      const shot = await page.screenshot();
      same = prev !== undefined && shot.equals(prev) ? same + 1 : 0;
      prev = shot;
      if (same >= STABLE_SHOTS - 1) {
        stable = true;
        break;
      }
      await page.waitForTimeout(INTERVAL_MS);
    }
    log(stable
      ? `page unchanged over ${STABLE_SHOTS} screenshots ${INTERVAL_MS / 1000} s apart, ${((Date.now() - tUp) / 1000).toFixed(1)} s after the app was up`
      : `WARNING: page still changing after ${opts.timeout} s; taking the screenshot anyway`);

    const webgl = await page.evaluate(() => {
      const c = document.createElement("canvas");
      const gl = c.getContext("webgl2") ?? c.getContext("webgl");
      if (!gl) return "none";
      const ext = gl.getExtension("WEBGL_debug_renderer_info");
      return ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
    });
    await fsp.mkdir(path.dirname(opts.out), { recursive: true });
    await page.screenshot({ path: opts.out });
    // The playback bar's clock is a text field (the sidebar's start and end are plain text).
    const shownTime = await page.evaluate(() =>
      [...document.querySelectorAll("input")].map((i) => i.value).find((v) => /\d{1,2}:\d{2}:\d{2}|^\d+\.\d{9}$/.test(v)),
    );
    // Anything the app shows as an alert (toasts, panel errors) is worth a look at the picture.
    const alerts = await page.evaluate(() =>
      [...document.querySelectorAll('[role="alert"]')].map((e) => e.innerText.trim()).filter((t) => t !== ""),
    );
    for (const a of alerts) log(`WARNING: the app shows an alert: ${a.replace(/\s+/g, " ").slice(0, 300)}`);
    log(`WebGL renderer: ${webgl}`);
    log(`playback clock shows: ${shownTime ?? "(not found)"}; asked for ${rfc3339(seekNs)} (start + ${seekS.toFixed(3)} s)`);
    log(`wrote ${opts.out} (${opts.width}x${opts.height}) in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
    done = true;
  } finally {
    // On a failure, what the page showed then helps more than the error alone.
    if (!done && page !== undefined) {
      const failed = opts.out.replace(/(\.png)?$/i, ".failed.png");
      try {
        await page.screenshot({ path: failed });
        log(`the page at the failure: ${failed}`);
      } catch {
        // the page is gone
      }
    }
    await context.close();
    server.close();
    await fsp.rm(userDataDir, { recursive: true, force: true });
    if (blocked.size > 0) log(`blocked requests to other hosts: ${[...blocked].join(", ")}`);
    for (const p of [...new Set(problems)].slice(0, 20)) log(p);
  }
}

main().catch((e) => {
  console.error("[screenshot] failed:", process.env.DEBUG ? e?.stack ?? e : e?.message ?? e);
  process.exit(1);
});
