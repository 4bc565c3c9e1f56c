"""The stroke animation: the arm, the wheel turning, the pushrim and the wrist path.

In the page it is a canvas with play/pause and a time scrubber, drawn by a small inline script
over the solved or recorded trajectory (no external library, no fetch: the data is a JSON block in
the page). For slides the same motion is written as a GIF (drawn with Pillow).

The drawing is the planar (sagittal) frame of the model (docs/modelling-choices.md#planar-frame):
e_y up, e_x along ``horizon_reference``, which points backwards, so the athlete faces left and a
forward-rolling wheel turns counterclockwise. The shoulder is the origin; the elbow and wrist follow
from the horizon angles and the segment lengths (thesis 9.1); the wheel's radial line turns with
the wheel angle, in the direction from the hub to the hand (the wheel segment during Push).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

SLOW_MOTION = 0.25
"""Playback speed of the page and the GIF (a stroke lasts about half a second)."""
GIF_FRAMES = 24
"""At most this many frames in the GIF (sub-sampled evenly)."""


@dataclass(frozen=True)
class ArmMotion:
    """Sampled planar motion (m, s, rad): times ``t`` (n,), shoulder/elbow/wrist (n, 2), the hub
    (n, 2), the wheel angle (n,), the pushrim and wheel radii, and per sample the index of its phase
    in ``phase_names``."""

    t: np.ndarray
    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    hub: np.ndarray
    wheel_angle: np.ndarray
    pushrim_radius: float
    wheel_radius: float
    phase: np.ndarray
    phase_names: tuple[str, ...]

    @classmethod
    def from_angles(cls, t, theta_up, theta_fore, wheel_angle, *, upper_arm: float, forearm: float, hub,
                    pushrim_radius: float, wheel_radius: float, phase, phase_names) -> "ArmMotion":
        """The arm from its horizon angles (thesis 9.1): elbow = shoulder + L1 (cos th_up, sin th_up),
        wrist = elbow + L2 (cos th_fore, sin th_fore), the shoulder at the origin; ``hub`` is the
        shoulder -> hub vector, one for all samples or one per sample."""
        t = np.asarray(t, float)
        sh = np.zeros((len(t), 2))
        el = sh + upper_arm * np.column_stack([np.cos(theta_up), np.sin(theta_up)])
        wr = el + forearm * np.column_stack([np.cos(theta_fore), np.sin(theta_fore)])
        hub = np.broadcast_to(np.asarray(hub, float), (len(t), 2)).copy()
        ok = np.isfinite(el).all(1) & np.isfinite(wr).all(1) & np.isfinite(hub).all(1) & np.isfinite(wheel_angle)
        if ok.sum() < 2:
            from wheelchair_ros.report.errors import ReportSourceError
            raise ReportSourceError("animation", "fewer than two samples with the arm angles, the hub and the "
                                    "wheel angle all known: nothing to animate")
        return cls(t[ok], sh[ok], el[ok], wr[ok], hub[ok], np.asarray(wheel_angle, float)[ok], float(pushrim_radius),
                   float(wheel_radius), np.asarray(phase, int)[ok], tuple(phase_names))

    def as_json(self) -> str:
        r = lambda a: np.round(np.asarray(a, float), 5).tolist()  # noqa: E731  0.01 mm, far below a pixel
        return json.dumps({"t": r(self.t), "sh": r(self.shoulder), "el": r(self.elbow), "wr": r(self.wrist),
                           "hub": r(self.hub), "wheel": r(self.wheel_angle), "Rp": self.pushrim_radius,
                           "Rw": self.wheel_radius, "phase": self.phase.tolist(), "names": list(self.phase_names),
                           "speed": SLOW_MOTION})


SCRIPT = """
(function(){
const d=JSON.parse(document.getElementById('anim-data').textContent);
const c=document.getElementById('anim-canvas'),g=c.getContext('2d');
const s=document.getElementById('anim-scrub'),b=document.getElementById('anim-play'),
      r=document.getElementById('anim-time');
const n=d.t.length,W=c.width,H=c.height,P=20;
let x0=1e9,x1=-1e9,y0=1e9,y1=-1e9;
function grow(x,y){x0=Math.min(x0,x);x1=Math.max(x1,x);y0=Math.min(y0,y);y1=Math.max(y1,y);}
for(let i=0;i<n;i++){grow(...d.sh[i]);grow(...d.el[i]);grow(...d.wr[i]);
  grow(d.hub[i][0]-d.Rw,d.hub[i][1]-d.Rw);grow(d.hub[i][0]+d.Rw,d.hub[i][1]+d.Rw);}
const k=Math.min((W-2*P)/(x1-x0),(H-2*P-16)/(y1-y0));
const X=x=>P+(x-x0)*k, Y=y=>H-P-(y-y0)*k;
function circle(p,R,style,w){g.beginPath();g.arc(X(p[0]),Y(p[1]),R*k,0,2*Math.PI);g.strokeStyle=style;
  g.lineWidth=w;g.stroke();}
function draw(i){
  g.clearRect(0,0,W,H);const h=d.hub[i],a=d.wheel[i];
  circle(h,d.Rw,'#999',2);circle(h,d.Rp,'#3a7',2);
  for(let j=0;j<6;j++){const q=a+Math.PI+j*Math.PI/3;g.beginPath();g.moveTo(X(h[0]),Y(h[1]));
    g.lineTo(X(h[0]+d.Rw*Math.cos(q)),Y(h[1]+d.Rw*Math.sin(q)));g.strokeStyle=j?'#ccc':'#c33';
    g.lineWidth=j?1:3;g.stroke();}
  g.beginPath();for(let j=0;j<n;j++){const w=d.wr[j];j?g.lineTo(X(w[0]),Y(w[1])):g.moveTo(X(w[0]),Y(w[1]));}
  g.strokeStyle='#8ad';g.lineWidth=1;g.stroke();
  g.beginPath();g.moveTo(X(d.sh[i][0]),Y(d.sh[i][1]));g.lineTo(X(d.el[i][0]),Y(d.el[i][1]));
  g.lineTo(X(d.wr[i][0]),Y(d.wr[i][1]));g.strokeStyle='#124';g.lineWidth=5;g.stroke();
  for(const p of [d.sh[i],d.el[i],d.wr[i],h]){g.beginPath();g.arc(X(p[0]),Y(p[1]),4,0,2*Math.PI);
    g.fillStyle='#124';g.fill();}
  const label=d.names[d.phase[i]]+'  t = '+d.t[i].toFixed(3)+' s';
  g.fillStyle='#000';g.font='14px sans-serif';g.fillText(label,P,16);
  r.textContent=label;s.value=i;
}
let playing=false,start=null,from=0;
function index(t){let lo=0,hi=n-1;while(lo<hi){const m=(lo+hi+1)>>1;if(d.t[m]<=t)lo=m;else hi=m-1;}return lo;}
function step(ts){if(!playing)return;if(start===null){start=ts;from=d.t[+s.value];}
  const span=d.t[n-1]-d.t[0];let t=from+(ts-start)/1000*d.speed;
  if(t>d.t[n-1])t=d.t[0]+((t-d.t[0])%span);draw(index(t));requestAnimationFrame(step);}
b.addEventListener('click',()=>{playing=!playing;b.textContent=playing?'Pause':'Play';start=null;
  if(playing)requestAnimationFrame(step);});
s.addEventListener('input',()=>{start=null;draw(+s.value);});
s.max=n-1;draw(0);
})();
"""


def canvas_html(motion: ArmMotion, caption: str) -> str:
    """The animation block: canvas, play/pause, scrubber, the data as JSON and the inline script."""
    import html

    data = motion.as_json().replace("</", "<\\/")
    return (f'<div id="anim"><canvas id="anim-canvas" width="640" height="420"></canvas><div>'
            f'<button id="anim-play" type="button">Play</button> '
            f'<input id="anim-scrub" type="range" min="0" max="{len(motion.t) - 1}" value="0" step="1" '
            f'style="width:420px" aria-label="time"> <span id="anim-time"></span></div>'
            f'<p class="meta">{html.escape(caption)}</p>'
            f'<script type="application/json" id="anim-data">{data}</script><script>{SCRIPT}</script></div>')


GIF_SIZE = (480, 360)
"""The GIF's size in pixels (drawn at twice the size and scaled down: smooth lines)."""


def gif(motion: ArmMotion, title: str) -> bytes:
    """The same motion as a GIF (at :data:`SLOW_MOTION`, at most :data:`GIF_FRAMES` frames), drawn
    as the page's script draws its canvas: the wheel with its spokes (the red one turns with the
    wheel angle), the pushrim, the wrist path, the arm with its joints, the phase and time, and a
    0.1 m scale bar. Pillow draws each frame directly (a matplotlib figure per frame took ~1 s a GIF)."""
    import io

    from PIL import Image, ImageDraw, ImageFont

    m = motion
    idx = np.unique(np.linspace(0, len(m.t) - 1, min(GIF_FRAMES, len(m.t))).round().astype(int))
    ss = 2                                                   # supersampling
    W, H = GIF_SIZE[0] * ss, GIF_SIZE[1] * ss
    pad, top = 14 * ss, 22 * ss
    pts = np.concatenate([m.shoulder, m.elbow, m.wrist, m.hub - m.wheel_radius, m.hub + m.wheel_radius])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo[1] -= 0.03                                            # room for the scale bar
    k = min((W - 2 * pad) / (hi[0] - lo[0]), (H - 2 * pad - top) / (hi[1] - lo[1]))

    def px(p) -> tuple[float, float]:
        return pad + (p[0] - lo[0]) * k, H - pad - (p[1] - lo[1]) * k

    try:
        font = ImageFont.load_default(size=13 * ss)
    except TypeError:                                        # Pillow < 10.1: the bitmap font
        font = ImageFont.load_default()
    base = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(base)
    d.line([px(w) for w in m.wrist], fill="#88aadd", width=ss, joint="curve")
    x0, y0 = px((lo[0], lo[1] + 0.01))
    d.line([(x0, y0), (x0 + 0.1 * k, y0)], fill="black", width=2 * ss)
    d.text((x0 + 0.05 * k, y0 - 3 * ss), "0.1 m", fill="black", font=font, anchor="ms")
    frames, palette = [], None
    for i in idx:
        im = base.copy()
        d = ImageDraw.Draw(im)
        h = m.hub[i]
        for radius, colour in ((m.wheel_radius, "#999999"), (m.pushrim_radius, "#33aa77")):
            (cx, cy), r = px(h), radius * k
            d.ellipse([cx - r, cy - r, cx + r, cy + r], outline=colour, width=2 * ss)
        for j in (*range(1, 6), 0):                          # the red spoke last, on top
            a = m.wheel_angle[i] + np.pi + j * np.pi / 3
            d.line([px(h), px(h + m.wheel_radius * np.array([np.cos(a), np.sin(a)]))],
                   fill="#cc3333" if j == 0 else "#cccccc", width=(3 if j == 0 else 1) * ss)
        d.line([px(m.shoulder[i]), px(m.elbow[i]), px(m.wrist[i])], fill="#112244", width=5 * ss, joint="curve")
        for p in (m.shoulder[i], m.elbow[i], m.wrist[i], h):
            cx, cy = px(p)
            d.ellipse([cx - 4 * ss, cy - 4 * ss, cx + 4 * ss, cy + 4 * ss], fill="#112244")
        d.text((pad, 6 * ss), f"{title}: {m.phase_names[m.phase[i]]}, t = {m.t[i]:.3f} s", fill="black", font=font)
        im = im.resize(GIF_SIZE, Image.Resampling.BOX)       # 2 x 2 averages: the anti-aliasing
        # one palette for all frames (the first frame's, which holds every colour), no dithering
        palette = palette or im.quantize(colors=64, dither=Image.Dither.NONE)
        frames.append(im.quantize(palette=palette, dither=Image.Dither.NONE))
    dt = float(np.median(np.diff(m.t[idx]))) if len(idx) > 1 else 0.04
    duration_ms = int(round(1000.0 * min(1.0, max(0.04, dt / SLOW_MOTION))))
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)
    return buf.getvalue()
