//! `underwater-enhance`: synthesise underwater images with ground truth, enhance, score.
//!
//! ```text
//! underwater-enhance enhance IN OUT [--method tuned|paper|dcp|udcp|hazelines|per-channel] [--maps DIR]
//!                    [--white-balance none|gray-world|shades-of-gray|white-patch]
//!                    [--background segment|dark-channel|R,G,B]
//!     IN and OUT images, or directories: every PNG/JPEG/TIFF frame of IN (by name) to OUT,
//!     one enhancer kept across the frames (maps to DIR/<frame>/)
//! underwater-enhance synth CLEAN DEPTH OUT --water TYPE [--depth-scale M] [--background-depth M]
//! underwater-enhance metrics IMG [--reference REF] [--json]
//! underwater-enhance completions SHELL
//! ```
//! DEPTH: a 16-bit PNG in millimetres (0 = unknown: taken as the farthest known depth) or a
//! 32-bit float TIFF in metres; `--depth-scale` multiplies it (default 1). Images are 8-bit
//! RGB; `-` reads an image from standard input or writes PNG to standard output. Exit codes:
//! 0, 1 for bad input (one line on stderr), 2 for a usage error.
use std::borrow::Cow;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::{CommandFactory, Parser, Subcommand};
use core_math::validate::ParamGuard;
use image::{DynamicImage, GenericImageView};
use serde_json::json;
use underwater_enhance::planes::Rgb;
use underwater_enhance::wb::{WhiteBalance, white_balance_in_place};
use underwater_enhance::{color, dcp, formation, hazelines, improved, paper, quality};

/// Underwater image enhancement and its ground truth: synthesise underwater images through
/// the Jerlov water types, enhance them (the paper's pipeline and the classic baselines), score
/// them.
#[derive(Parser)]
#[command(name = "underwater-enhance", version, about)]
struct Cli {
    #[command(subcommand)]
    verb: Verb,
}

#[derive(Subcommand)]
enum Verb {
    /// Enhance an image, or every PNG/JPEG/TIFF frame of a directory (by name) into another,
    /// one enhancer kept across the frames.
    Enhance {
        /// The image or directory (`-`: an image on standard input).
        input: String,
        /// The output image or directory (`-`: PNG on standard output).
        output: String,
        /// tuned (default), paper, dcp, udcp, hazelines or per-channel.
        #[arg(long, default_value = "tuned",
              value_parser = ["tuned", "paper", "dcp", "udcp", "hazelines", "per-channel"])]
        method: String,
        /// Write the intermediate maps into DIR (DIR/<frame>/ for a directory).
        #[arg(long)]
        maps: Option<PathBuf>,
        /// none, gray-world, shades-of-gray or white-patch (default: the method's own).
        #[arg(long, value_parser = ["none", "gray-world", "shades-of-gray", "white-patch"])]
        white_balance: Option<String>,
        /// The background light (tuned and paper): segment, dark-channel or R,G,B.
        #[arg(long)]
        background: Option<String>,
    },
    /// Render a clean image and its depth map through a Jerlov water type.
    Synth {
        /// The clean 8-bit RGB image (`-`: standard input).
        clean: String,
        /// The depth map: 16-bit PNG in millimetres (0 = unknown: the farthest known depth) or a
        /// 32-bit float TIFF in metres.
        depth: String,
        /// The underwater image (`-`: PNG on standard output).
        out: String,
        /// I, IA, IB, II, III, 1C, 3C, 5C, 7C or 9C.
        #[arg(long)]
        water: String,
        /// Multiplies the depth map.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        depth_scale: f64,
        /// The depth of the background light, m.
        #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
        background_depth: f64,
    },
    /// Score an image: UIQM and UCIQE, and PSNR, SSIM and CIEDE2000 against a reference.
    Metrics {
        /// The image (`-`: standard input).
        img: String,
        /// The reference image.
        #[arg(long)]
        reference: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print a shell completion script.
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

/// Reads an image; `-` is standard input (its format guessed from its bytes).
fn open(path: &str) -> Result<DynamicImage, String> {
    if path == "-" {
        let mut bytes = Vec::new();
        std::io::stdin()
            .read_to_end(&mut bytes)
            .map_err(|e| format!("cannot read standard input: {e}"))?;
        return image::load_from_memory(&bytes)
            .map_err(|e| format!("cannot read standard input: {e}"));
    }
    image::open(path).map_err(|e| format!("cannot read {path}: {e}"))
}

fn colour(path: &str) -> Result<Rgb, String> {
    Rgb::from_dynamic(&open(path)?, path).map_err(|e| e.to_string())
}

/// Writes an image; `-` is PNG on standard output.
fn save(img: &Rgb, path: &str) -> Result<(), String> {
    let img = img.to_image();
    if path == "-" {
        let mut bytes = std::io::Cursor::new(Vec::new());
        img.write_to(&mut bytes, image::ImageFormat::Png)
            .map_err(|e| format!("cannot encode PNG: {e}"))?;
        return std::io::stdout()
            .write_all(bytes.get_ref())
            .map_err(|e| format!("cannot write standard output: {e}"));
    }
    img.save(path)
        .map_err(|e| format!("cannot write {path}: {e}"))
}

fn save_map(v: &[f32], w: usize, h: usize, path: &std::path::Path) -> Result<(), String> {
    let buf: Vec<u8> = v
        .iter()
        .map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    image::GrayImage::from_raw(w as u32, h as u32, buf)
        .ok_or("map size")?
        .save(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// A 0/1 map of a mask (the bright area).
fn mask_map(m: &[bool]) -> Cow<'static, [f32]> {
    m.iter().map(|&b| f32::from(u8::from(b))).collect()
}

/// The method of an `enhance` run, with the enhancer that keeps its planes between the
/// frames of a directory (tuned and paper).
struct Session {
    method: String,
    /// `None`: the method's own default (shades of gray for paper and per-channel, else none).
    balance: Option<Option<WhiteBalance>>,
    pipeline: Pipeline,
}

/// A method with its parameters checked (and its tables built) once for every frame.
enum Pipeline {
    /// `tuned` or `paper`.
    Paper(paper::Enhancer),
    Dcp,
    Udcp,
    HazeLines(hazelines::HazeLines),
    PerChannel(improved::Improved),
}

impl Session {
    fn new(
        method: String,
        balance: Option<Option<WhiteBalance>>,
        background: Option<paper::Background>,
    ) -> Result<Self, String> {
        let e = |e: underwater_enhance::Error| e.to_string();
        let pipeline = match method.as_str() {
            "tuned" | "paper" => {
                let mut q = if method == "tuned" {
                    paper::PaperParams::tuned()
                } else {
                    paper::PaperParams::default()
                };
                if let Some(b) = balance {
                    q.white_balance = b;
                }
                if let Some(b) = background {
                    q.background = b;
                }
                Pipeline::Paper(paper::Enhancer::new(q).map_err(e)?)
            }
            "dcp" | "udcp" | "hazelines" | "per-channel" if background.is_some() => {
                return Err(format!(
                    "--background is for --method tuned or paper, not {method}"
                ));
            }
            "dcp" => Pipeline::Dcp,
            "udcp" => Pipeline::Udcp,
            "hazelines" => {
                Pipeline::HazeLines(hazelines::HazeLinesParams::default().check().map_err(e)?)
            }
            "per-channel" => {
                let mut q = improved::ImprovedParams::default();
                if let Some(b) = balance {
                    q.paper.white_balance = b;
                }
                Pipeline::PerChannel(q.check().map_err(e)?)
            }
            o => {
                return Err(format!(
                    "--method {o}: expected tuned, paper, dcp, udcp, hazelines or per-channel"
                ));
            }
        };
        Ok(Self {
            method,
            balance,
            pipeline,
        })
    }

    /// Enhances `input` into `output` (and its maps into `maps`); the line to print.
    fn file(&mut self, input: &str, output: &str, maps: Option<&Path>) -> Result<String, String> {
        let img = colour(input)?;
        let (w, h) = (img.width, img.height);
        let p = dcp::DcpParams::default();
        let e = |e: underwater_enhance::Error| format!("{input}: {e}");
        // (file, map) pairs written with --maps
        let mut out_maps: Vec<(&str, Cow<[f32]>)> = Vec::new();
        let mut water = None;
        // tuned and paper: the stepwise floor (None inside: not applied)
        let mut floor: Option<Option<f32>> = None;
        let method = self.method.as_str();
        let (mut image, background) = match &mut self.pipeline {
            Pipeline::Paper(stream) => {
                let from_segment =
                    stream.params().background == paper::Background::BrightestSegment;
                let r = stream.enhance(&img).map_err(e)?;
                floor = Some(r.floor);
                if maps.is_some() {
                    let l = &r.segments.labels;
                    // superpixel boundaries (white) and the brightest superpixel (gray) if it
                    // gave the background light: Fig. 2(a)
                    let edges = (0..w * h)
                        .map(|i| {
                            let (x, y) = (i % w, i / w);
                            let edge =
                                (x + 1 < w && l[i] != l[i + 1]) || (y + 1 < h && l[i] != l[i + w]);
                            if edge {
                                1.0
                            } else if from_segment && l[i] == r.background_segment {
                                0.5
                            } else {
                                0.0
                            }
                        })
                        .collect();
                    out_maps.push(("superpixels.png", Cow::Owned(edges)));
                    out_maps.push(("bright_area.png", mask_map(&r.bright)));
                    out_maps.push((
                        "transmission_dcp.png",
                        Cow::Borrowed(&r.dcp_transmission[..]),
                    ));
                    out_maps.push((
                        "transmission_raw.png",
                        Cow::Borrowed(&r.raw_transmission[..]),
                    ));
                    out_maps.push(("transmission.png", Cow::Borrowed(&r.transmission[..])));
                }
                (Cow::Borrowed(&r.image), r.background)
            }
            d @ (Pipeline::Dcp | Pipeline::Udcp) => {
                let r = if matches!(d, Pipeline::Dcp) {
                    dcp::dcp(&img, &p)
                } else {
                    dcp::udcp(&img, &p)
                }
                .map_err(e)?;
                out_maps.push(("transmission_raw.png", r.raw_transmission.into()));
                out_maps.push(("transmission.png", r.transmission.into()));
                (Cow::Owned(r.image), r.background)
            }
            Pipeline::HazeLines(lines) => {
                let r = lines.enhance(&img).map_err(e)?;
                out_maps.push(("transmission_raw.png", r.raw_transmission.into()));
                out_maps.push(("transmission.png", r.transmission.into()));
                water = Some(r.water);
                (Cow::Owned(r.image), r.background)
            }
            Pipeline::PerChannel(m) => {
                let r = m.enhance(&img).map_err(e)?;
                out_maps.push(("bright_area.png", mask_map(&r.bright)));
                out_maps.push(("transmission_raw.png", r.raw_transmission.into()));
                out_maps.push(("transmission.png", r.transmission.into()));
                water = Some(r.water);
                (Cow::Owned(r.image), r.background)
            }
        };
        // the baselines have no balance of their own: applied to their result when asked
        if let (Some(Some(m)), "dcp" | "udcp" | "hazelines") = (self.balance, method) {
            white_balance_in_place(image.to_mut(), m);
        }
        save(&image, output)?;
        if let Some(dir) = maps {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            for (name, m) in &out_maps {
                save_map(m, w, h, &dir.join(name))?;
            }
        }
        Ok(format!(
            "wrote {output} ({method}; background light {:.3} {:.3} {:.3}{}{})",
            background[0],
            background[1],
            background[2],
            water.map_or(String::new(), |w| format!("; water type {w}")),
            match floor {
                None => String::new(),
                Some(None) => "; no stepwise floor".to_string(),
                Some(Some(f)) => format!("; stepwise floor t ≥ {f:.3} in the bright area"),
            }
        ))
    }
}

/// The images of a directory (PNG, JPEG, TIFF by extension), sorted by name.
fn frames(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("cannot read {}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension().and_then(|x| x.to_str()).is_some_and(|x| {
                    ["png", "jpg", "jpeg", "tif", "tiff"].contains(&x.to_ascii_lowercase().as_str())
                })
        })
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(format!("{}: no PNG, JPEG or TIFF images", dir.display()));
    }
    Ok(v)
}

fn enhance_cmd(
    input: String,
    output: String,
    method: String,
    maps: Option<PathBuf>,
    white_balance: Option<String>,
    background: Option<String>,
) -> Result<String, String> {
    let balance = match white_balance.as_deref() {
        None => None,
        Some("none") => Some(None),
        Some("gray-world") => Some(Some(WhiteBalance::GrayWorld)),
        Some("shades-of-gray") => Some(Some(WhiteBalance::ShadesOfGray(6.0))),
        Some("white-patch") => Some(Some(WhiteBalance::WhitePatch(0.99))),
        Some(o) => {
            return Err(format!(
                "--white-balance {o}: expected none, gray-world, shades-of-gray or white-patch"
            ));
        }
    };
    let background = match background.as_deref() {
        None => None,
        Some("segment") => Some(paper::Background::BrightestSegment),
        Some("dark-channel") => Some(paper::Background::DarkChannel),
        Some(o) => {
            let v: Vec<f32> = o
                .split(',')
                .map(|x| x.trim().parse::<f32>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    format!("--background {o}: expected segment, dark-channel or R,G,B")
                })?;
            let [r, g, b] = v[..] else {
                return Err(format!(
                    "--background {o}: expected segment, dark-channel or R,G,B (three values)"
                ));
            };
            // the range is PaperParams::validate's, reported with the first frame
            Some(paper::Background::Given([r, g, b]))
        }
    };
    let mut session = Session::new(method, balance, background)?;
    if input == "-" || !Path::new(&input).is_dir() {
        let line = session.file(&input, &output, maps.as_deref())?;
        return Ok(if output == "-" { String::new() } else { line });
    }
    // a directory of frames: each frame to OUT under its own name, its maps to MAPS/<stem>/,
    // one enhancer for the whole sequence
    let out = Path::new(&output);
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {output}: {e}"))?;
    let same = |a: &str, b: &Path| {
        std::fs::canonicalize(a)
            .ok()
            .is_some_and(|a| Some(a) == std::fs::canonicalize(b).ok())
    };
    if same(&input, out) {
        return Err(format!(
            "{output}: the output directory is the input directory (frames would be overwritten)"
        ));
    }
    let list = frames(Path::new(&input))?;
    let t0 = std::time::Instant::now();
    for f in &list {
        let name = f.file_name().unwrap_or_default();
        let stem = f.file_stem().unwrap_or_default();
        let line = session.file(
            &f.to_string_lossy(),
            &out.join(name).to_string_lossy(),
            maps.as_ref().map(|m| m.join(stem)).as_deref(),
        )?;
        eprintln!("{line}");
    }
    Ok(format!(
        "wrote {} frames to {output} ({}; {:.1} ms per frame with reading and writing)",
        list.len(),
        session.method,
        t0.elapsed().as_secs_f64() * 1e3 / list.len() as f64
    ))
}

/// Depth in metres from a 16-bit PNG (mm; 0 = unknown → farthest) or a float TIFF (m).
fn depth(path: &str, w: usize, h: usize, scale: f32) -> Result<Vec<f32>, String> {
    let img = open(path)?;
    let (dw, dh) = img.dimensions();
    if (dw as usize, dh as usize) != (w, h) {
        return Err(format!("{path}: depth is {dw}×{dh}, the image {w}×{h}"));
    }
    let d = match &img {
        DynamicImage::ImageLuma16(g) => formation::depth_from_mm(g.as_raw(), scale),
        DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_) => {
            formation::fill_depth(img.to_luma32f().into_raw(), scale)
        }
        o => {
            return Err(format!(
                "{path}: depth must be 16-bit gray (mm) or float (m), got {:?}",
                o.color()
            ));
        }
    };
    d.map_err(|e| format!("{path}: {e}"))
}

fn synth_cmd(
    clean_path: &str,
    depth_path: &str,
    out: &str,
    water: &str,
    scale: f64,
    bdepth: f64,
) -> Result<String, String> {
    if clean_path == "-" && depth_path == "-" {
        return Err("only one of CLEAN and DEPTH can be standard input".into());
    }
    if !(scale.is_finite() && scale > 0.0) {
        return Err(format!("--depth-scale {scale} must be > 0"));
    }
    if core_math::validate::finite(bdepth).is_err() {
        return Err(format!(
            "--background-depth {bdepth} must be a number of metres"
        ));
    }
    let water = formation::water(water).map_err(|e| e.to_string())?;
    let clean = colour(clean_path)?;
    let d = depth(depth_path, clean.width, clean.height, scale as f32)?;
    let (img, m) =
        formation::render(&clean, &d, &water, bdepth as f32).map_err(|e| e.to_string())?;
    save(&img, out)?;
    if out == "-" {
        return Ok(String::new());
    }
    Ok(format!(
        "wrote {out} (water {}, depth {:.2}-{:.2} m, background light {:.3} {:.3} {:.3})",
        water.name,
        d.iter().copied().fold(f32::INFINITY, f32::min),
        d.iter().copied().fold(0.0f32, f32::max),
        m.background[0],
        m.background[1],
        m.background[2]
    ))
}

fn metrics_cmd(path: &str, reference: Option<String>, as_json: bool) -> Result<String, String> {
    let x = colour(path)?;
    let (m, c) = (quality::uiqm(&x), quality::uciqe(&x));
    let mut v = json!({"uiqm": m.uiqm, "uicm": m.uicm, "uism": m.uism, "uiconm": m.uiconm,
        "uciqe": c.uciqe});
    let mut text = format!("UIQM {:.3}, UCIQE {:.4}", m.uiqm, c.uciqe);
    if let Some(reference) = reference {
        let y = colour(&reference)?;
        if (x.width, x.height) != (y.width, y.height) {
            return Err(format!(
                "{path} is {}×{}, {reference} {}×{}",
                x.width, x.height, y.width, y.height
            ));
        }
        let (xi, yi) = (x.to_image(), y.to_image());
        let psnr = core_math::metrics::psnr(&xi, &yi, 255.0).map_err(|e| e.to_string())?;
        let ssim = core_math::metrics::ssim(&xi, &yi, 255.0).map_err(|e| e.to_string())?;
        let de = color::mean_ciede2000(&x, &y);
        v["psnr_db"] = json!(psnr);
        v["ssim"] = json!(ssim);
        v["ciede2000"] = json!(de);
        text = format!("PSNR {psnr:.2} dB, SSIM {ssim:.4}, CIEDE2000 {de:.2}, {text}");
    }
    if as_json {
        serde_json::to_string_pretty(&v).map_err(|e| e.to_string())
    } else {
        Ok(text)
    }
}

fn run(cli: Cli) -> Result<String> {
    let out = match cli.verb {
        Verb::Enhance {
            input,
            output,
            method,
            maps,
            white_balance,
            background,
        } => enhance_cmd(input, output, method, maps, white_balance, background),
        Verb::Synth {
            clean,
            depth,
            out,
            water,
            depth_scale,
            background_depth,
        } => synth_cmd(&clean, &depth, &out, &water, depth_scale, background_depth),
        Verb::Metrics {
            img,
            reference,
            json,
        } => metrics_cmd(&img, reference, json),
        Verb::Completions { shell } => {
            let mut out = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "underwater-enhance", &mut out);
            Ok(String::from_utf8_lossy(&out).into_owned())
        }
    };
    out.map_err(anyhow::Error::msg)
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(s) => {
            let s = s.trim_end();
            if !s.is_empty() {
                println!("{s}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!(
                "underwater-enhance: {}",
                format!("{e:#}").replace('\n', " ")
            );
            ExitCode::FAILURE
        }
    }
}
