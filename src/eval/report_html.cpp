// The self-contained HTML report: inline SVG plots, a summary table and a three.js 3D view.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "robustcap/base/escape_xml.h"
#include "robustcap/base/error.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/eval/report.h"
#include "web/three_module.h"


namespace robustcap::eval {
namespace assets = web::assets;

namespace {


std::string base64(const unsigned char* data, std::size_t size) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  for (std::size_t i = 0; i < size; i += 3) {
    const unsigned v = (unsigned(data[i]) << 16) | (i + 1 < size ? unsigned(data[i + 1]) << 8 : 0u) |
                       (i + 2 < size ? unsigned(data[i + 2]) : 0u);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < size ? kAlphabet[(v >> 6) & 63] : '=';
    out += i + 2 < size ? kAlphabet[v & 63] : '=';
  }
  return out;
}

std::string fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

// JSON inside <script> must not contain "</": the HTML parser would end the script there.
std::string script_safe(std::string json) {
  std::string out;
  out.reserve(json.size());
  for (std::size_t i = 0; i < json.size(); ++i) {
    if (json[i] == '<' && i + 1 < json.size() && json[i + 1] == '/') {
      out += "<\\/";
      ++i;
    } else {
      out += json[i];
    }
  }
  return out;
}

std::string summary_row(const std::string& name, const SequenceMetrics& m, bool is_mean) {
  std::string r = is_mean ? "<tr class=\"mean\">" : "<tr>";
  r += "<td>" + escape_xml(name) + "</td><td>" + std::to_string(m.frames) + "</td>";
  r += "<td>" + fixed(m.mpjpe_m * 1000, 1) + "</td><td>" + fixed(m.pa_mpjpe_m * 1000, 1) + "</td>";
  r += "<td>" + (m.has_mesh ? fixed(m.pve_m * 1000, 1) : std::string("&ndash;")) + "</td>";
  r += "<td>" + fixed(m.sip_error_deg, 2) + "</td><td>" + fixed(m.angular_error_deg, 2) + "</td>";
  r += "<td>" + fixed(m.joint_position_error_cm, 2) + "</td><td>" + fixed(m.jitter_km_s3, 3) + "</td>";
  for (std::size_t a = 0; a < kTranslationAlignments.size(); ++a) {
    r += "<td>" + (m.has_translation ? fixed(m.translation_error_m[a] * 100, 2) : std::string("&ndash;")) + "</td>";
  }
  return r + "</tr>\n";
}

// Camera frame (x right, y down, z forward) to the viewer's y-up frame: a half turn about x.
nlohmann::json view_joints(const std::vector<Vec3f>& joints, int frames, int stride) {
  nlohmann::json a = nlohmann::json::array();
  for (int t = 0; t < frames; t += stride) {
    for (int j = 0; j < body::kNumJoints; ++j) {
      const Vec3f& p = joints[static_cast<std::size_t>(t * body::kNumJoints + j)];
      a.push_back(std::round(p.x() * 1000.0) / 1000.0);
      a.push_back(std::round(-p.y() * 1000.0) / 1000.0);
      a.push_back(std::round(-p.z() * 1000.0) / 1000.0);
    }
  }
  return a;
}

constexpr const char* kStyle = R"css(
:root { --ink:#1f2933; --muted:#616e7c; --line:#e4e7eb; --accent:#d64545; --truth:#2680c2; }
* { box-sizing: border-box; }
body { margin:0; font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; color:var(--ink);
       background:#f5f7fa; }
header { background:#1f2933; color:#fff; padding:22px 36px 18px; }
header h1 { margin:0 0 6px; font-size:22px; font-weight:600; letter-spacing:.2px; }
header p { margin:2px 0; color:#cbd2d9; font-size:13px; }
main { max-width:1180px; margin:0 auto; padding:18px 28px 40px; }
section { background:#fff; border:1px solid var(--line); border-radius:8px; padding:16px 20px; margin:18px 0;
          box-shadow:0 1px 2px rgba(31,41,51,.05); }
h2 { font-size:17px; margin:0 0 12px; }
h3 { font-size:14px; margin:18px 0 8px; color:var(--muted); }
table { border-collapse:collapse; width:100%; font-size:13px; font-variant-numeric: tabular-nums; }
th, td { padding:6px 8px; text-align:right; border-bottom:1px solid var(--line); white-space:nowrap; }
th:first-child, td:first-child { text-align:left; }
th { background:#f0f4f8; font-weight:600; }
th small { display:block; font-weight:400; color:var(--muted); }
tr.mean td { font-weight:700; border-top:2px solid #9aa5b1; }
.plots svg { max-width:100%; height:auto; display:block; margin:6px 0 14px; border:1px solid var(--line); border-radius:6px; }
.viewer { display:flex; gap:16px; flex-wrap:wrap; align-items:flex-start; }
#view { width:760px; height:460px; border-radius:6px; overflow:hidden; background:#0f1720; position:relative; }
#view canvas { display:block; }
.controls { flex:1; min-width:260px; font-size:13px; }
.controls label { display:block; margin:10px 0 4px; color:var(--muted); }
.controls select, .controls input[type=range] { width:100%; }
.controls button { margin-top:10px; padding:6px 14px; border:1px solid #9aa5b1; border-radius:5px; background:#fff;
                   cursor:pointer; font-size:13px; }
.key { display:inline-block; width:12px; height:12px; border-radius:3px; vertical-align:-1px; margin-right:6px; }
.readout { font-family: ui-monospace, Menlo, Consolas, monospace; margin-top:10px; line-height:1.6; }
details > summary { cursor:pointer; font-weight:600; font-size:15px; margin:4px 0; }
)css";

// The viewer: imports the embedded three.js from a blob: URL (works from file://, needs no network).
constexpr const char* kViewerScript = R"js(
const data = JSON.parse(document.getElementById('rc-data').textContent);
const b64 = document.getElementById('rc-three').textContent.trim();
const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
const THREE = await import(URL.createObjectURL(new Blob([bytes], { type: 'text/javascript' })));

const host = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setSize(host.clientWidth, host.clientHeight);
host.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x0f1720);
const camera = new THREE.PerspectiveCamera(45, host.clientWidth / host.clientHeight, 0.05, 200);
scene.add(new THREE.HemisphereLight(0xffffff, 0x334455, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(3, 6, 4);
scene.add(sun);

const parents = data.parents;
function makeSkeleton(color) {
  const group = new THREE.Group();
  const material = new THREE.MeshStandardMaterial({ color, roughness: 0.5, metalness: 0.05 });
  const joints = [];
  const sphere = new THREE.SphereGeometry(0.03, 16, 12);
  for (let j = 0; j < 24; ++j) {
    const m = new THREE.Mesh(sphere, material);
    group.add(m);
    joints.push(m);
  }
  const positions = new Float32Array(23 * 2 * 3);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  const lines = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color }));
  group.add(lines);
  scene.add(group);
  return { joints, positions, geometry, group };
}
const predicted = makeSkeleton(0xef4e4e);
const truth = makeSkeleton(0x47a3f3);
const refined = makeSkeleton(0x57b85a);
let grid = null;

function setPose(skel, flat, frame) {
  const base = frame * 72;
  for (let j = 0; j < 24; ++j) {
    skel.joints[j].position.set(flat[base + 3 * j], flat[base + 3 * j + 1], flat[base + 3 * j + 2]);
  }
  let k = 0;
  for (let j = 1; j < 24; ++j) {
    const p = parents[j];
    for (const i of [p, j]) {
      skel.positions[k++] = flat[base + 3 * i];
      skel.positions[k++] = flat[base + 3 * i + 1];
      skel.positions[k++] = flat[base + 3 * i + 2];
    }
  }
  skel.geometry.attributes.position.needsUpdate = true;
  skel.geometry.computeBoundingSphere();
}

let seq = null, frame = 0, playing = true, last = null, accum = 0;
const orbit = { azimuth: 0.6, elevation: 0.25, distance: 3.2, target: new THREE.Vector3() };
function placeCamera() {
  const c = Math.cos(orbit.elevation);
  camera.position.set(orbit.target.x + orbit.distance * c * Math.sin(orbit.azimuth),
                      orbit.target.y + orbit.distance * Math.sin(orbit.elevation),
                      orbit.target.z + orbit.distance * c * Math.cos(orbit.azimuth));
  camera.lookAt(orbit.target);
}

const slider = document.getElementById('frame');
const readout = document.getElementById('readout');
function selectSequence(index) {
  seq = data.sequences[index];
  frame = 0;
  slider.max = String(seq.view_frames - 1);
  // Frame the motion: centre on the truth's mean root position, floor at its lowest joint.
  let minY = Infinity, cx = 0, cy = 0, cz = 0;
  const n = seq.view_frames;
  for (let t = 0; t < n; ++t) {
    cx += seq.truth[t * 72]; cy += seq.truth[t * 72 + 1]; cz += seq.truth[t * 72 + 2];
    for (let j = 0; j < 24; ++j) minY = Math.min(minY, seq.truth[t * 72 + 3 * j + 1], seq.predicted[t * 72 + 3 * j + 1]);
  }
  orbit.target.set(cx / n, cy / n, cz / n);
  if (grid) scene.remove(grid);
  grid = new THREE.GridHelper(12, 24, 0x52606d, 0x323f4b);
  grid.position.set(orbit.target.x, minY - 0.01, orbit.target.z);
  scene.add(grid);
  placeCamera();
  show();
}
function show() {
  setPose(predicted, seq.predicted, frame);
  setPose(truth, seq.truth, frame);
  refined.group.visible = !!seq.refined;
  document.getElementById('refined-key').style.display = seq.refined ? '' : 'none';
  if (seq.refined) setPose(refined, seq.refined, frame);
  slider.value = String(frame);
  const original = frame * seq.stride;
  const m = seq.mpjpe_mm[original];
  const r = seq.refined_mpjpe_mm ? seq.refined_mpjpe_mm[original] : undefined;
  const c = seq.confidence.length ? seq.confidence[original] : null;
  readout.textContent = `frame ${original} / ${seq.frames - 1}  (${(original / seq.fps).toFixed(2)} s)\n` +
      `MPJPE ${m === undefined ? '-' : m.toFixed(1)} mm` + (r === undefined ? '' : `, refined ${r.toFixed(1)} mm`) +
      (c === null ? '' : `\nconfidence ${c.toFixed(2)}`);
  renderer.render(scene, camera);
  window.__robustcapFramesDrawn = (window.__robustcapFramesDrawn || 0) + 1;
}

const select = document.getElementById('sequence');
data.sequences.forEach((s, i) => select.add(new Option(s.name, String(i))));
select.addEventListener('change', () => selectSequence(Number(select.value)));
slider.addEventListener('input', () => { frame = Number(slider.value); show(); });
const play = document.getElementById('play');
play.addEventListener('click', () => { playing = !playing; play.textContent = playing ? 'Pause' : 'Play'; });

let drag = null;
renderer.domElement.addEventListener('pointerdown', e => { drag = { x: e.clientX, y: e.clientY }; });
window.addEventListener('pointerup', () => { drag = null; });
window.addEventListener('pointermove', e => {
  if (!drag) return;
  orbit.azimuth -= (e.clientX - drag.x) * 0.008;
  orbit.elevation = Math.max(-0.2, Math.min(1.4, orbit.elevation + (e.clientY - drag.y) * 0.006));
  drag = { x: e.clientX, y: e.clientY };
  placeCamera();
  show();
});
renderer.domElement.addEventListener('wheel', e => {
  e.preventDefault();
  orbit.distance = Math.max(1, Math.min(30, orbit.distance * Math.exp(e.deltaY * 0.001)));
  placeCamera();
  show();
}, { passive: false });

function tick(now) {
  if (last !== null && playing && seq) {
    accum += (now - last) / 1000;
    const step = seq.stride / seq.fps;
    if (accum >= step) {
      const advance = Math.floor(accum / step);
      accum -= advance * step;
      frame = (frame + advance) % seq.view_frames;
      show();
    }
  }
  last = now;
  requestAnimationFrame(tick);
}
selectSequence(0);
requestAnimationFrame(tick);
window.__robustcapViewerReady = true;
)js";

}  // namespace

bool report_has_three_js() noexcept { return assets::kThreeModuleJs_size > 0; }

std::string render_html_report(std::span<const SequenceReport> sequences, const SequenceMetrics* mean,
                               const ReportOptions& options) {
  options.validate();
  if (!report_has_three_js()) {
    throw Error(ErrorKind::kUnsupported,
                "this robustcap was built without three.js (web/node_modules/three missing when CMake ran): "
                "run `npm ci` in web/ (or scripts/setup.sh), re-run CMake and rebuild to write HTML reports");
  }
  if (sequences.empty()) throw Error(ErrorKind::kValue, "report: no sequences");

  std::string html;
  html += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  html += "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n";
  html += "<title>" + escape_xml(options.title) + "</title>\n<style>" + std::string(kStyle) + "</style>\n</head>\n<body>\n";
  html += "<header><h1>" + escape_xml(options.title) + "</h1>\n";
  const SequenceMetrics& first = sequences.front().metrics;
  html += std::string("<p>MPJPE / PA-MPJPE on ") +
          (first.keypoint_set == KeypointSet::kH36m14 ? "the 14 H36M keypoints (first 14 regressor rows, pelvis-centred)"
                                                       : "the 24 SMPL joints (no regressor given), root at the origin") +
          "; both motions put through the same body, root at the origin, root orientation kept.</p>\n";
  for (const auto& note : options.notes) html += "<p>" + escape_xml(note) + "</p>\n";
  html += "</header>\n<main>\n";

  // Summary table.
  html += "<section><h2>Summary</h2>\n<table>\n<tr><th>sequence</th><th>frames</th><th>MPJPE<small>mm</small></th>"
          "<th>PA-MPJPE<small>mm</small></th><th>PVE<small>mm</small></th><th>SIP err<small>deg</small></th>"
          "<th>angular err<small>deg</small></th><th>joint pos err<small>cm</small></th>"
          "<th>jitter<small>km/s&sup3;</small></th><th>tran err<small>cm, none</small></th>"
          "<th>tran err<small>cm, first</small></th><th>tran err<small>cm, last</small></th></tr>\n";
  for (const auto& s : sequences) {
    html += summary_row(s.name, s.metrics, false);
    if (s.refined_metrics) html += summary_row(s.name + " refined", *s.refined_metrics, false);
  }
  if (mean && sequences.size() > 1) html += summary_row("mean", *mean, true);
  html += "</table>\n";
  for (const auto& plot : summary_plots(sequences)) html += "<div class=\"plots\">" + plot.svg + "</div>\n";
  html += "</section>\n";

  // 3D view.
  nlohmann::json data;
  data["parents"] = std::vector<int>(body::kParents.begin(), body::kParents.end());
  data["sequences"] = nlohmann::json::array();
  for (const auto& s : sequences) {
    const int frames = s.metrics.frames;
    const int stride = std::max(1, (frames + options.max_view_frames - 1) / options.max_view_frames);
    nlohmann::json e;
    e["name"] = s.name;
    e["frames"] = frames;
    e["fps"] = s.fps;
    e["stride"] = stride;
    e["view_frames"] = (frames + stride - 1) / stride;
    e["predicted"] = view_joints(s.predicted_joints, frames, stride);
    e["truth"] = view_joints(s.true_joints, frames, stride);
    nlohmann::json mpjpe = nlohmann::json::array();
    for (double v : s.metrics.mpjpe_per_frame_m) mpjpe.push_back(std::round(v * 10000.0) / 10.0);
    e["mpjpe_mm"] = mpjpe;
    if (s.refined_metrics && !s.refined_joints.empty()) {
      e["refined"] = view_joints(s.refined_joints, frames, stride);
      nlohmann::json refined_mpjpe = nlohmann::json::array();
      for (double v : s.refined_metrics->mpjpe_per_frame_m) refined_mpjpe.push_back(std::round(v * 10000.0) / 10.0);
      e["refined_mpjpe_mm"] = refined_mpjpe;
    }
    nlohmann::json conf = nlohmann::json::array();
    for (float c : s.confidence) conf.push_back(std::round(c * 1000.0f) / 1000.0f);
    e["confidence"] = conf;
    data["sequences"].push_back(e);
  }
  html += "<section><h2>Prediction against truth</h2>\n<div class=\"viewer\">\n<div id=\"view\"></div>\n"
          "<div class=\"controls\">\n<div><span class=\"key\" style=\"background:#ef4e4e\"></span>prediction"
          "&nbsp;&nbsp;<span class=\"key\" style=\"background:#47a3f3\"></span>truth"
          "<span id=\"refined-key\" style=\"display:none\">&nbsp;&nbsp;<span class=\"key\" style=\"background:#57b85a\">"
          "</span>refined</span></div>\n"
          "<label for=\"sequence\">sequence</label><select id=\"sequence\"></select>\n"
          "<label for=\"frame\">frame</label><input id=\"frame\" type=\"range\" min=\"0\" max=\"0\" value=\"0\">\n"
          "<button id=\"play\">Pause</button>\n<pre class=\"readout\" id=\"readout\"></pre>\n"
          "<p style=\"color:#616e7c\">Drag to orbit, scroll to zoom. Camera-frame positions shown y-up "
          "(a half turn about the camera's x axis).</p>\n</div>\n</div>\n</section>\n";

  // Per-sequence plots.
  for (std::size_t i = 0; i < sequences.size(); ++i) {
    const auto& s = sequences[i];
    html += "<section>\n<details" + std::string(i == 0 ? " open" : "") + "><summary>" + escape_xml(s.name) +
            " &mdash; plots</summary>\n<div class=\"plots\">\n";
    if (!s.episodes.empty()) {
      html += "<h3>Vision-failure episodes: ";
      for (std::size_t k = 0; k < s.episodes.size(); ++k) html += (k ? ", " : "") + escape_xml(s.episodes[k].label);
      html += "</h3>\n";
    }
    for (const auto& plot : sequence_plots(s)) html += plot.svg;
    html += "</div>\n</details>\n</section>\n";
  }
  html += "</main>\n";
  html += "<script type=\"application/json\" id=\"rc-data\">" + script_safe(data.dump()) + "</script>\n";
  html += "<script type=\"text/plain\" id=\"rc-three\">" + base64(assets::kThreeModuleJs, assets::kThreeModuleJs_size) +
          "</script>\n";
  html += "<script type=\"module\">" + std::string(kViewerScript) + "</script>\n</body>\n</html>\n";
  return html;
}

}  // namespace robustcap::eval
