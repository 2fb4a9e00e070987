#!/usr/bin/env node
// Reference outputs of the embedded detector models from the npm TFJS runtime
// (@tensorflow/tfjs-core, -converter, -backend-wasm 4.22.0), for the C++
// executor's tests (tests/proxy/tfjs_test.cpp, docs/detectors.md).
//
//   node scripts/tfjs_reference.mjs [--renders DIR] [--models DIR] [--out DIR] [--keep-inputs]
//
// --renders: a folder with open_body_posed.png and open_body_mean.png as
//   written by `render_body_pictures --size 256` (default: renders them with
//   build/bin/render_body_pictures into a temporary folder).
// --models: data/models/detectors (scripts/fetch_models.sh).
// --out: tests/fixtures/tfjs.
// --keep-inputs: read the input_<k>.png already in --out instead of cutting
//   new ones from renders (adds a model's references without moving the
//   others' inputs).
//
// Inputs (all made by the project, no photos): three 256x256 RGB tiles cut
// from the renders, the third composited onto a synthetic colour gradient
// with deterministic noise. Each is written as input_<k>.png. The models see:
//   thunder   [1,256,256,3] int32 = the PNG's bytes;
//   lightning [1,192,192,3] int32 = the PNG nearest-downsampled: output
//             pixel (i, j) takes source pixel (floor(i*4/3), floor(j*4/3));
//   selfie    [1,256,256,3] float32 = the PNG's bytes / 255;
//   blazepose [1,256,256,3] float32 = the same (blazepose-full).
// Outputs: reference.json (keypoints [17][3] = (y, x, score) per model and
// input; BlazePose's presence score "blazepose_presence") and selfie_<k>.png
// and blazepose_<k>.png, the person probability p as a 16-bit gray PNG
// (round(p * 65535), so quantisation error <= 7.7e-6).
//
// The runtime is installed with npm into .cache/tfjs (git-ignored) on first
// use. Models are loaded with tf.io.fromMemory, as a browser app would.
import { execFileSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';

const ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const TFJS_VERSION = '4.22.0';

function arg(name, fallback) {
  const i = process.argv.indexOf(name);
  return i >= 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}
const modelsDir = path.resolve(arg('--models', path.join(ROOT, 'data/models/detectors')));
const outDir = path.resolve(arg('--out', path.join(ROOT, 'tests/fixtures/tfjs')));
let rendersDir = arg('--renders', '');

// ---- PNG (8-bit RGB/RGBA decode, 8-bit RGB and 16-bit gray encode) ----
const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();
function crc32(buf) {
  let c = 0xffffffff;
  for (const b of buf) c = CRC_TABLE[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}
function decodePng(file) {
  const b = fs.readFileSync(file);
  let off = 8, w = 0, h = 0, ct = 0;
  const idat = [];
  while (off < b.length) {
    const len = b.readUInt32BE(off), type = b.toString('ascii', off + 4, off + 8);
    const data = b.subarray(off + 8, off + 8 + len);
    if (type === 'IHDR') {
      w = data.readUInt32BE(0); h = data.readUInt32BE(4); ct = data[9];
      if (data[8] !== 8 || (ct !== 2 && ct !== 6) || data[12] !== 0)
        throw new Error(`${file}: only 8-bit non-interlaced RGB/RGBA PNGs`);
    } else if (type === 'IDAT') idat.push(data);
    off += 12 + len;
  }
  const bpp = ct === 6 ? 4 : 3, stride = w * bpp;
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const px = new Uint8Array(h * stride);
  for (let y = 0; y < h; y++) {
    const f = raw[y * (stride + 1)], src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? px[y * stride + x - bpp] : 0, up = y > 0 ? px[(y - 1) * stride + x] : 0;
      const c = x >= bpp && y > 0 ? px[(y - 1) * stride + x - bpp] : 0;
      let v = src[x];
      if (f === 1) v += a;
      else if (f === 2) v += up;
      else if (f === 3) v += (a + up) >> 1;
      else if (f === 4) {
        const p = a + up - c, pa = Math.abs(p - a), pb = Math.abs(p - up), pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? up : c;
      }
      px[y * stride + x] = v & 0xff;
    }
  }
  const rgb = new Uint8Array(w * h * 3);
  for (let i = 0; i < w * h; i++) for (let k = 0; k < 3; k++) rgb[i * 3 + k] = px[i * bpp + k];
  return { w, h, rgb };
}
function chunk(type, data) {
  const len = Buffer.alloc(4); len.writeUInt32BE(data.length);
  const td = Buffer.concat([Buffer.from(type, 'ascii'), data]);
  const crc = Buffer.alloc(4); crc.writeUInt32BE(crc32(td));
  return Buffer.concat([len, td, crc]);
}
function encodePng(file, w, h, bytesPerPixel, colourType, bitDepth, rowBytes) {
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0); ihdr.writeUInt32BE(h, 4);
  ihdr[8] = bitDepth; ihdr[9] = colourType;
  const stride = w * bytesPerPixel, raw = Buffer.alloc(h * (stride + 1));
  for (let y = 0; y < h; y++) Buffer.from(rowBytes(y)).copy(raw, y * (stride + 1) + 1);
  const sig = Buffer.from([137, 80, 78, 71, 13, 10, 26, 10]);
  fs.writeFileSync(file, Buffer.concat([sig, chunk('IHDR', ihdr),
    chunk('IDAT', zlib.deflateSync(raw, { level: 9 })), chunk('IEND', Buffer.alloc(0))]));
}
const saveRgbPng = (file, w, h, rgb) =>
  encodePng(file, w, h, 3, 2, 8, (y) => rgb.subarray(y * w * 3, (y + 1) * w * 3));
function saveProb16Png(file, w, h, prob) {
  encodePng(file, w, h, 2, 0, 16, (y) => {
    const row = Buffer.alloc(w * 2);
    for (let x = 0; x < w; x++)
      row.writeUInt16BE(Math.round(Math.min(1, Math.max(0, prob[y * w + x])) * 65535), x * 2);
    return row;
  });
}

// ---- inputs ----
function tile(img, col, row) {  // 256x256 tile of a render_body_pictures grid (4 px borders)
  const out = new Uint8Array(256 * 256 * 3), x0 = 4 + col * 260, y0 = 4 + row * 260;
  for (let y = 0; y < 256; y++)
    for (let x = 0; x < 256; x++)
      for (let k = 0; k < 3; k++) out[(y * 256 + x) * 3 + k] = img.rgb[((y0 + y) * img.w + x0 + x) * 3 + k];
  return out;
}
function onGradient(rgb) {  // near-white background -> gradient + noise; body tinted warm
  let s = 12345;
  const rnd = () => ((s = (s * 1103515245 + 12345) & 0x7fffffff) / 0x7fffffff);
  const out = new Uint8Array(rgb.length);
  for (let y = 0; y < 256; y++)
    for (let x = 0; x < 256; x++) {
      const i = (y * 256 + x) * 3, r = rgb[i], g = rgb[i + 1], b = rgb[i + 2];
      const bg = Math.min(r, g, b) > 235;
      const n = (rnd() - 0.5) * 30;
      const v = bg ? [40 + 150 * x / 255 + n, 90 + 80 * y / 255 + n, 160 - 100 * x / 255 + n]
                   : [b * 0.95, g * 0.8, r * 0.6];
      for (let k = 0; k < 3; k++) out[i + k] = Math.max(0, Math.min(255, Math.round(v[k])));
    }
  return out;
}
function nearest192(rgb) {
  const out = new Uint8Array(192 * 192 * 3);
  for (let i = 0; i < 192; i++)
    for (let j = 0; j < 192; j++) {
      const si = Math.floor(i * 4 / 3), sj = Math.floor(j * 4 / 3);
      for (let k = 0; k < 3; k++) out[(i * 192 + j) * 3 + k] = rgb[(si * 256 + sj) * 3 + k];
    }
  return out;
}

// ---- runtime ----
function requireTfjs() {
  const dir = path.join(ROOT, '.cache/tfjs');
  const pkgs = ['tfjs-core', 'tfjs-converter', 'tfjs-backend-wasm'].map((p) => `@tensorflow/${p}@${TFJS_VERSION}`);
  const ok = ['tfjs-core', 'tfjs-converter', 'tfjs-backend-wasm'].every((p) => {
    try {
      return JSON.parse(fs.readFileSync(path.join(dir, 'node_modules/@tensorflow', p, 'package.json'))).version === TFJS_VERSION;
    } catch { return false; }
  });
  if (!ok) {
    fs.mkdirSync(dir, { recursive: true });
    if (!fs.existsSync(path.join(dir, 'package.json')))
      fs.writeFileSync(path.join(dir, 'package.json'), '{"name":"tfjs-reference","private":true}\n');
    console.log(`[tfjs_reference] npm install ${pkgs.join(' ')} into ${dir}`);
    execFileSync('npm', ['install', '--no-audit', '--no-fund', '--ignore-scripts', ...pkgs], { cwd: dir, stdio: 'inherit' });
  }
  const req = createRequire(path.join(dir, 'package.json'));
  const tf = req('@tensorflow/tfjs-core');
  req('@tensorflow/tfjs-backend-wasm');
  return { tf, converter: req('@tensorflow/tfjs-converter') };
}

async function loadModel(tf, converter, name) {
  const json = JSON.parse(fs.readFileSync(path.join(modelsDir, `${name}.json`), 'utf8'));
  const weightSpecs = json.weightsManifest.flatMap((g) => g.weights);
  const shards = json.weightsManifest.flatMap((g) => g.paths.map((p) => fs.readFileSync(path.join(modelsDir, p))));
  const all = Buffer.concat(shards);
  const weightData = all.buffer.slice(all.byteOffset, all.byteOffset + all.byteLength);
  const model = await converter.loadGraphModel(tf.io.fromMemory({ modelTopology: json.modelTopology, weightSpecs, weightData }));
  return model;
}

async function main() {
  if (!fs.existsSync(path.join(modelsDir, 'selfie.json'))) {
    console.error(`[tfjs_reference] ${modelsDir} has no models: run scripts/fetch_models.sh first`);
    process.exit(1);
  }
  const keep = process.argv.includes('--keep-inputs');
  let inputs;
  if (keep) {
    inputs = [0, 1, 2].map((k) => decodePng(path.join(outDir, `input_${k}.png`)).rgb);
  } else {
    if (!rendersDir) {
      rendersDir = fs.mkdtempSync(path.join(os.tmpdir(), 'renders-'));
      execFileSync(path.join(ROOT, 'build/bin/render_body_pictures'), ['--out-dir', rendersDir, '--size', '256'], { stdio: 'inherit' });
    }
    const posed = decodePng(path.join(rendersDir, 'open_body_posed.png'));
    const mean = decodePng(path.join(rendersDir, 'open_body_mean.png'));
    inputs = [tile(posed, 3, 0), tile(posed, 1, 1), onGradient(tile(mean, 0, 0))];
  }

  const { tf, converter } = requireTfjs();
  await tf.setBackend('wasm');
  await tf.ready();
  const thunder = await loadModel(tf, converter, 'movenet-thunder');
  const lightning = await loadModel(tf, converter, 'movenet-lightning');
  const selfie = await loadModel(tf, converter, 'selfie');
  const blazepose = await loadModel(tf, converter, 'blazepose-full');

  fs.mkdirSync(outDir, { recursive: true });
  const ref = {
    generated_by: 'scripts/tfjs_reference.mjs',
    runtime: `@tensorflow/tfjs-core/-converter/-backend-wasm ${TFJS_VERSION}, backend ${tf.getBackend()}, node ${process.version}`,
    keypoint_layout: '[17][3] = (y, x, score), y and x normalised to the model input',
    inputs: [],
  };
  for (let k = 0; k < inputs.length; k++) {
    const rgb = inputs[k];
    const pngName = `input_${k}.png`;
    saveRgbPng(path.join(outDir, pngName), 256, 256, rgb);
    const t256 = tf.tensor(Int32Array.from(rgb), [1, 256, 256, 3], 'int32');
    const t192 = tf.tensor(Int32Array.from(nearest192(rgb)), [1, 192, 192, 3], 'int32');
    const tf01 = tf.tensor(Float32Array.from(rgb, (v) => v / 255), [1, 256, 256, 3], 'float32');
    const kp = async (model, x) => {
      const y = model.execute(x);
      const a = await y.array();
      y.dispose();
      return a[0][0];
    };
    const entry = { image: pngName, thunder: await kp(thunder, t256), lightning: await kp(lightning, t192) };
    const m = selfie.execute(tf01);
    const prob = await m.data();
    m.dispose();
    entry.selfie = `selfie_${k}.png`;
    let sum = 0;
    for (const p of prob) sum += p;
    entry.selfie_mean = sum / prob.length;
    saveProb16Png(path.join(outDir, entry.selfie), 256, 256, prob);
    // blazepose-full: outputs by signature name; only the segmentation and
    // the presence score are used (proxy/detectors.h).
    const [seg, flag] = blazepose.execute(tf01, ['Identity_1:0', 'Identity_3:0']);
    const bprob = await seg.data();
    entry.blazepose = `blazepose_${k}.png`;
    entry.blazepose_presence = (await flag.data())[0];
    tf.dispose([seg, flag]);
    saveProb16Png(path.join(outDir, entry.blazepose), 256, 256, bprob);
    ref.inputs.push(entry);
    tf.dispose([t256, t192, tf01]);
    console.log(`[tfjs_reference] ${pngName}: thunder mean score ${(entry.thunder.reduce((s, r) => s + r[2], 0) / 17).toFixed(3)}, selfie mean ${entry.selfie_mean.toFixed(3)}, blazepose presence ${entry.blazepose_presence.toFixed(3)}`);
  }
  fs.writeFileSync(path.join(outDir, 'reference.json'), JSON.stringify(ref, null, 1) + '\n');
  console.log(`[tfjs_reference] wrote ${outDir}`);
}

main().catch((e) => { console.error(`[tfjs_reference] ${e.stack || e}`); process.exit(1); });
