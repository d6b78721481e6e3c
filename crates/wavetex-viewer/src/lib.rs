//! wavetex-viewer: a local viewer of a `.wtex` model in the browser (`wavetex view`).
//!
//! A small HTTP server ([`Server`], on `tiny_http`) bound to the loopback address serves one
//! self-contained page ([`PAGE`]: drag to turn, sliders for the light and the distance,
//! toggles for the rendering mode, the file's size and the nearest captured view) and renders
//! each frame with the Rust renderer: [`Viewer::render`] is [`wavetex::Model::render_interactive`]
//! (the coverage of `wavetex render`, one texel lookup per pixel and triangle, back faces
//! skipped when the mesh is closed; within 8-bit RMSE 1 of [`wavetex::Model::render`]) for the
//! camera and light of a [`ViewQuery`].
//!
//! - Camera: an azimuth, elevation and distance about the model's turntable
//!   ([`wavetex_render::Turntable`], whose module gives the conventions); the camera is the
//!   base camera (the first view of `--views`, or one framing the object from the first
//!   captured camera centre) turned, tilted and moved, so the view at the base elevation and
//!   distance and azimuth `a0 + 360 k / N` is `wavetex render --orbit N`'s frame `k`.
//! - Light: azimuth from the camera's azimuth and elevation, as `render --light-azimuth
//!   --light-elevation`; at the base light's own angles, the base light turned with the camera
//!   (as `render --orbit`).
//! - Requests ([`Viewer::respond`]): `GET /` (the page), `GET /info.json` (the model and the
//!   defaults), `GET /render.png?az=&el=&dist=&laz=&lel=&mode=&w=&h=` (every key optional).
//!   Only `GET` and `HEAD`, no body, a URL of at most [`ViewerParams::max_url_bytes`], a `Host`
//!   naming the loopback address (no DNS rebinding), a bounded image size; anything else is a
//!   4xx response with a message, never a panic.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::Arc;

use wavetex::model::Model;
use wavetex::{RenderOptions, Rendered};
use wavetex_geometry::{Camera, Light};
use wavetex_render::{framing_camera, resize_camera, Turntable};

/// The page, self-contained (script and style inline).
pub const PAGE: &str = include_str!("page.html");

/// Errors of the viewer.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The server could not listen on the address.
    #[error("cannot listen on {addr}: {message}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        message: String,
    },
    /// An option is invalid.
    #[error("option {name}: {message}")]
    BadOption {
        /// The option.
        name: String,
        /// Why.
        message: String,
    },
}

/// Options of the viewer.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewerParams {
    /// Default image size (width, height); `None`: the capture's, scaled so the longer side is
    /// 512.
    pub size: Option<(u32, u32)>,
    /// Antialiasing sub-samples per pixel axis.
    pub samples_per_axis: u32,
    /// Shadow map resolution.
    pub shadow_resolution: u32,
    /// Most pixels of one rendered image.
    pub max_pixels: u64,
    /// Longest request URL accepted.
    pub max_url_bytes: usize,
}

impl Default for ViewerParams {
    fn default() -> Self {
        Self {
            size: None,
            samples_per_axis: 2,
            shadow_resolution: RenderOptions::default().shadow_resolution,
            max_pixels: 1 << 22,
            max_url_bytes: 2048,
        }
    }
}

/// What a rendered image shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The reflection model plus the decoded residual (what `wavetex render` draws).
    Full,
    /// The reflection model alone (`render --no-residual`).
    Model,
    /// The diffuse (Lambertian) model alone.
    Diffuse,
    /// The specular model alone.
    Specular,
}

impl Mode {
    /// Every mode's query name, in the page's order.
    pub const NAMES: [&'static str; 4] = ["full", "model", "diffuse", "specular"];

    fn parse(s: &str) -> Option<Mode> {
        Some(match s {
            "full" => Mode::Full,
            "model" => Mode::Model,
            "diffuse" => Mode::Diffuse,
            "specular" => Mode::Specular,
            _ => return None,
        })
    }
}

/// One view the page asks for (angles in degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewQuery {
    /// Camera azimuth about the turntable axis.
    pub azimuth: f64,
    /// Camera elevation above the turntable plane.
    pub elevation: f64,
    /// Camera distance from the turntable origin.
    pub distance: f64,
    /// Light azimuth from the camera's.
    pub light_azimuth: f64,
    /// Light elevation.
    pub light_elevation: f64,
    /// What to draw.
    pub mode: Mode,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
}

/// A response: status, content type, body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// HTTP status.
    pub status: u16,
    /// Content type.
    pub content_type: &'static str,
    /// Body.
    pub body: Vec<u8>,
    /// Extra headers.
    pub headers: Vec<(&'static str, String)>,
}

impl Reply {
    fn text(status: u16, message: impl Into<String>) -> Reply {
        let mut body = message.into().into_bytes();
        body.push(b'\n');
        Reply {
            status,
            content_type: "text/plain; charset=utf-8",
            body,
            headers: Vec::new(),
        }
    }
}

/// A model ready to be viewed.
#[derive(Debug)]
pub struct Viewer {
    model: Model,
    name: String,
    base: Camera,
    light: Light,
    turntable: Turntable,
    defaults: ViewQuery,
    params: ViewerParams,
    /// Whether the mesh is closed and outward ([`wavetex_geometry::Mesh::is_closed_outward`]):
    /// then frames skip back faces.
    closed: bool,
    /// The captured conditions' shading, kept across frames for relighting.
    captured: wavetex::model::CapturedShading,
}

impl Viewer {
    /// A viewer of `model` (shown as `name`). `base`: the camera and light of the first view of
    /// the capture when known; otherwise a camera framing the object from the first captured
    /// camera centre and the first captured light.
    pub fn new(
        model: Model,
        name: String,
        base: Option<(Camera, Light)>,
        params: ViewerParams,
    ) -> Result<Viewer, ViewerError> {
        let bad = |name: &str, message: String| ViewerError::BadOption {
            name: name.into(),
            message,
        };
        if !(1..=8).contains(&params.samples_per_axis) {
            return Err(bad(
                "samples",
                format!(
                    "1 to 8 sub-samples per axis, got {}",
                    params.samples_per_axis
                ),
            ));
        }
        let Some(first) = model.conditions.first().copied() else {
            return Err(bad("model", "the model has no captured views".into()));
        };
        let centre = model.center();
        let (base, light) = match base {
            Some(b) => b,
            None => {
                let (w, h) = (model.meta.width.max(1), model.meta.height.max(1));
                let radius = model.mesh.bounding_sphere().1;
                let cam = framing_camera(
                    w,
                    h,
                    first.camera_center,
                    centre,
                    nalgebra::Vector3::y(),
                    radius,
                );
                (cam, first.light)
            }
        };
        let (w, h) = match params.size {
            Some(s) => s,
            None => {
                let (w, h) = (f64::from(base.width.max(1)), f64::from(base.height.max(1)));
                let s = 512.0 / w.max(h);
                (
                    ((w * s).round() as u32).max(1),
                    ((h * s).round() as u32).max(1),
                )
            }
        };
        if w == 0 || h == 0 || u64::from(w) * u64::from(h) > params.max_pixels {
            return Err(bad(
                "size",
                format!("{w}x{h}: 1 to {} pixels", params.max_pixels),
            ));
        }
        let turntable = model.turntable(&base);
        let c = base.center();
        let (laz, lel) = turntable.light_angles(&light, &c);
        let defaults = ViewQuery {
            azimuth: turntable.azimuth(&c),
            elevation: turntable.elevation(&c),
            distance: (c - turntable.origin).norm(),
            light_azimuth: laz,
            light_elevation: lel,
            mode: Mode::Full,
            width: w,
            height: h,
        };
        let closed = model.mesh.is_closed_outward();
        Ok(Viewer {
            closed,
            captured: wavetex::model::CapturedShading::new(),
            model,
            name,
            base,
            light,
            turntable,
            defaults,
            params,
        })
    }

    /// The view shown when the page opens (the base camera and light).
    pub fn defaults(&self) -> ViewQuery {
        self.defaults
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The options of [`Model::render`] the viewer uses.
    pub fn render_options(&self, mode: Mode) -> RenderOptions {
        RenderOptions {
            residual: mode == Mode::Full,
            samples_per_axis: self.params.samples_per_axis,
            shadow_resolution: self.params.shadow_resolution,
            cull_back_faces: self.closed,
        }
    }

    /// Camera, light and turntable angle of `q`.
    pub fn condition(&self, q: &ViewQuery) -> (Camera, Light, Option<f64>) {
        let d = &self.defaults;
        let turn = q.azimuth - d.azimuth;
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        let camera = if same(q.elevation, d.elevation) && same(q.distance, d.distance) {
            self.turntable.orbit_camera(&self.base, turn)
        } else {
            self.turntable
                .camera_at(&self.base, turn, q.elevation, q.distance)
        };
        let camera = resize_camera(&camera, q.width, q.height);
        let light = if same(q.light_azimuth, d.light_azimuth)
            && same(q.light_elevation, d.light_elevation)
        {
            self.turntable.orbit_light(&self.light, turn)
        } else {
            self.turntable.light_at(
                &self.light,
                self.turntable.azimuth(&camera.center()),
                q.light_azimuth,
                q.light_elevation,
            )
        };
        (camera, light, self.turntable.turntable_deg(q.azimuth))
    }

    /// Renders `q` with the Rust renderer's interactive path (module doc).
    pub fn render(&self, q: &ViewQuery) -> Rendered {
        let (camera, light, deg) = self.condition(q);
        let opts = self.render_options(q.mode);
        match q.mode {
            Mode::Full | Mode::Model => self
                .model
                .view_cached(&self.captured)
                .render_interactive(&camera, &light, deg, &opts),
            Mode::Diffuse | Mode::Specular => {
                let cond = wavetex_render::Condition {
                    camera_center: camera.center(),
                    light,
                    turntable_deg: deg,
                };
                let lit = wavetex_render::lit_mask_where(
                    &self.model.mesh,
                    &self.model.atlas,
                    &light,
                    &opts.shadow_params(),
                    None,
                );
                let (d, s) = wavetex::model::model_texels(
                    &self.model.atlas,
                    &self.model.params,
                    &cond,
                    &lit,
                );
                let texels = if q.mode == Mode::Diffuse { d } else { s };
                wavetex::model::render_texel_values_interactive(
                    &self.model.mesh,
                    &self.model.atlas,
                    &camera,
                    &texels,
                    &opts.raster_params(&camera, self.model.mesh.bounding_sphere()),
                )
            }
        }
    }

    /// The page's data: the model, the defaults and the captured views' angles.
    pub fn info(&self) -> serde_json::Value {
        let d = &self.defaults;
        let captured: Vec<serde_json::Value> = self
            .model
            .conditions
            .iter()
            .enumerate()
            .map(|(i, c)| {
                serde_json::json!({
                    "index": i,
                    "azimuth": self.turntable.azimuth(&c.camera_center),
                    "elevation": self.turntable.elevation(&c.camera_center),
                    "turntable_deg": c.turntable_deg,
                })
            })
            .collect();
        serde_json::json!({
            "name": self.name,
            "bytes": self.model.file_bytes,
            "texels": self.model.atlas.texel_count,
            "triangles": self.model.mesh.triangles.len(),
            "views": self.model.conditions.len(),
            "keep": self.model.meta.keep,
            "samples_per_axis": self.params.samples_per_axis,
            "modes": Mode::NAMES,
            "defaults": {
                "az": d.azimuth, "el": d.elevation, "dist": d.distance,
                "laz": d.light_azimuth, "lel": d.light_elevation,
                "mode": "full", "w": d.width, "h": d.height,
            },
            "max_pixels": self.params.max_pixels,
            "captured": captured,
        })
    }

    /// Parses the query string of `/render.png` (every key optional, defaults from
    /// [`Viewer::defaults`]); the error is the message of a 400 response.
    pub fn parse_query(&self, query: &str) -> Result<ViewQuery, String> {
        let mut q = self.defaults;
        let mut seen: Vec<&str> = Vec::new();
        for pair in query.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
            if seen.contains(&k) {
                return Err(format!("{k}: given twice"));
            }
            seen.push(k);
            let num = |lo: f64, hi: f64| -> Result<f64, String> {
                match v.parse::<f64>() {
                    Ok(x) if x.is_finite() && (lo..=hi).contains(&x) => Ok(x),
                    Ok(_) => Err(format!("{k}: {v:?} is not in [{lo}, {hi}]")),
                    Err(_) => Err(format!("{k}: {v:?} is not a number")),
                }
            };
            let size = || -> Result<u32, String> {
                match v.parse::<u32>() {
                    Ok(x) if (1..=8192).contains(&x) => Ok(x),
                    _ => Err(format!("{k}: {v:?} is not a size from 1 to 8192")),
                }
            };
            let far = 1000.0 * self.defaults.distance.max(1e-9);
            match k {
                "az" => q.azimuth = num(-1e6, 1e6)?.rem_euclid(360.0),
                "el" => q.elevation = num(-89.0, 89.0)?,
                "dist" => {
                    q.distance = num(0.0, far)?;
                    if q.distance <= 0.0 {
                        return Err(format!("{k}: must be positive"));
                    }
                }
                "laz" => q.light_azimuth = num(-1e6, 1e6)?,
                "lel" => q.light_elevation = num(-90.0, 90.0)?,
                "mode" => {
                    q.mode = Mode::parse(v).ok_or_else(|| {
                        format!("mode: {v:?} is not one of {}", Mode::NAMES.join(", "))
                    })?
                }
                "w" => q.width = size()?,
                "h" => q.height = size()?,
                _ => {
                    return Err(format!(
                        "unknown parameter {k:?} (az, el, dist, laz, lel, mode, w, h)"
                    ))
                }
            }
        }
        let px = u64::from(q.width) * u64::from(q.height);
        if px > self.params.max_pixels {
            return Err(format!(
                "w, h: {}x{} is {px} pixels, over the viewer's limit of {}",
                q.width, q.height, self.params.max_pixels
            ));
        }
        Ok(q)
    }

    /// The response to a request (`method`, `url`: path and query, `host`: its `Host` header,
    /// `body_bytes`: its declared body length) from `remote`, for a server on `port`.
    pub fn respond(
        &self,
        method: &str,
        url: &str,
        host: Option<&str>,
        body_bytes: usize,
        remote: Option<IpAddr>,
        port: u16,
    ) -> Reply {
        if remote.is_some_and(|r| !r.is_loopback()) {
            return Reply::text(403, "only the loopback address is served");
        }
        let host_ok = host.is_some_and(|h| {
            let h = h.trim().to_ascii_lowercase();
            ["127.0.0.1", "localhost", "[::1]"]
                .iter()
                .any(|n| h == format!("{n}:{port}") || (port == 80 && h == *n))
        });
        if !host_ok {
            return Reply::text(
                403,
                "the Host header must name the loopback address and port",
            );
        }
        if method != "GET" && method != "HEAD" {
            return Reply::text(405, format!("{method}: only GET and HEAD"));
        }
        if body_bytes > 0 {
            return Reply::text(413, "requests carry no body");
        }
        if url.len() > self.params.max_url_bytes {
            return Reply::text(
                414,
                format!(
                    "URL of {} bytes, over {}",
                    url.len(),
                    self.params.max_url_bytes
                ),
            );
        }
        let (path, query) = url.split_once('?').unwrap_or((url, ""));
        match path {
            "/" | "/index.html" => {
                // The data goes into the page so it needs no second request; `<` escaped so
                // no string can close the script.
                let info = self.info().to_string().replace('<', "\\u003c");
                Reply {
                    status: 200,
                    content_type: "text/html; charset=utf-8",
                    body: PAGE.replace("/*INFO*/null", &info).into_bytes(),
                    headers: Vec::new(),
                }
            }
            "/info.json" => Reply {
                status: 200,
                content_type: "application/json",
                body: self.info().to_string().into_bytes(),
                headers: Vec::new(),
            },
            "/render.png" => match self.parse_query(query) {
                Err(message) => Reply::text(400, message),
                Ok(q) => {
                    let t = std::time::Instant::now();
                    let img = self.render(&q);
                    let ms = t.elapsed().as_secs_f64() * 1000.0;
                    match wavetex::io::encode_rendered_png_with(
                        &img,
                        false,
                        true,
                        wavetex::io::PngSpeed::Fast,
                    ) {
                        Ok(body) => Reply {
                            status: 200,
                            content_type: "image/png",
                            body,
                            headers: vec![
                                ("X-Render-Ms", format!("{ms:.1}")),
                                ("Cache-Control", "no-store".into()),
                            ],
                        },
                        Err(e) => Reply::text(500, format!("encoding the PNG: {e}")),
                    }
                }
            },
            _ => Reply::text(
                404,
                format!("{path}: not found (/, /info.json, /render.png)"),
            ),
        }
    }
}

/// A viewer listening on the loopback address.
pub struct Server {
    http: Arc<tiny_http::Server>,
    viewer: Viewer,
    addr: SocketAddr,
}

/// Stops a [`Server::serve`] loop from another thread.
#[derive(Clone)]
pub struct StopHandle(Arc<tiny_http::Server>);

impl StopHandle {
    /// Makes [`Server::serve`] return.
    pub fn stop(&self) {
        self.0.unblock();
    }
}

impl Server {
    /// Listens on `127.0.0.1:port` (0: a free port).
    pub fn bind(viewer: Viewer, port: u16) -> Result<Server, ViewerError> {
        let addr = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port);
        let http = tiny_http::Server::http(addr).map_err(|e| ViewerError::Bind {
            addr,
            message: e.to_string(),
        })?;
        let addr = http.server_addr().to_ip().unwrap_or(addr);
        Ok(Server {
            http: Arc::new(http),
            viewer,
            addr,
        })
    }

    /// The page's address, `http://127.0.0.1:PORT/`.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// A handle that stops [`Server::serve`].
    pub fn stop_handle(&self) -> StopHandle {
        StopHandle(Arc::clone(&self.http))
    }

    /// Answers requests, one at a time, until stopped. A request whose handling panics gets a
    /// 500 response; the server goes on.
    pub fn serve(&self) {
        for request in self.http.incoming_requests() {
            let host = request
                .headers()
                .iter()
                .find(|h| h.field.equiv("Host"))
                .map(|h| h.value.as_str().to_string());
            let method = request.method().as_str().to_string();
            let remote = request.remote_addr().map(|a| a.ip());
            let body = request.body_length().unwrap_or(0);
            let url = request.url().to_string();
            let reply = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                self.viewer.respond(
                    &method,
                    &url,
                    host.as_deref(),
                    body,
                    remote,
                    self.addr.port(),
                )
            }))
            .unwrap_or_else(|_| Reply::text(500, "internal error while rendering"));
            let mut response = tiny_http::Response::from_data(if method == "HEAD" {
                Vec::new()
            } else {
                reply.body
            })
            .with_status_code(reply.status);
            let mut headers = vec![("Content-Type", reply.content_type.to_string())];
            headers.extend(reply.headers);
            for (k, v) in headers {
                if let Ok(h) = tiny_http::Header::from_bytes(k.as_bytes(), v.as_bytes()) {
                    response.add_header(h);
                }
            }
            // A client that went away is no error of the server.
            let _ = request.respond(response);
        }
    }
}
