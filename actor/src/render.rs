//! Pictures of the simulated scene, drawn from the actual collider poses: a side view
//! (x-z) and a top view (x-y) of every link, finger, pad sensor, object, table and target.
//!
//! Each collider's shape is sampled in 3-D, projected, and filled as its convex hull,
//! far parts first. This is how a person checks that the arm looks like a UR3 and that
//! a grasp is real (the pad sensors turn green when they touch an object).

use crate::env::ur3::Scene;
use rapier3d::prelude::*;
use tiny_skia::{
    Color, FillRule, Paint, PathBuilder, Pixmap, PixmapPaint, Rect, Stroke, Transform,
};

/// Size of one view, pixels, and the world window it shows, m.
const VIEW_PX: u32 = 320;
const WINDOW: [f32; 2] = [-0.25, 0.75]; // horizontal axis (x) of both views
const SIDE_Z: [f32; 2] = [-0.1, 0.9];
const TOP_Y: [f32; 2] = [-0.5, 0.5];

#[derive(Clone, Copy, PartialEq)]
enum Part {
    Table,
    Arm,
    Gripper,
    Pad { touching: bool },
    Cube,
    Stick,
    Target,
}

impl Part {
    fn color(self) -> Color {
        let rgb = |r, g, b, a| Color::from_rgba8(r, g, b, a);
        match self {
            Part::Table => rgb(205, 180, 140, 255),
            Part::Arm => rgb(120, 150, 190, 255),
            Part::Gripper => rgb(60, 60, 70, 255),
            Part::Pad { touching: true } => rgb(40, 200, 60, 255),
            Part::Pad { touching: false } => rgb(230, 60, 60, 255),
            Part::Cube => rgb(220, 50, 40, 255),
            Part::Stick => rgb(140, 90, 40, 255),
            Part::Target => rgb(40, 180, 80, 140),
        }
    }
}

/// Points on a shape's surface, in the collider's frame (enough for a convex outline).
fn samples(shape: &dyn Shape) -> Vec<Vector> {
    let sphere = |c: Vector, r: f32, out: &mut Vec<Vector>| {
        for i in 0..8 {
            let a = i as f32 * std::f32::consts::TAU / 8.0;
            let (s, co) = a.sin_cos();
            out.push(c + Vector::new(r * co, r * s, 0.0));
            out.push(c + Vector::new(r * co, 0.0, r * s));
            out.push(c + Vector::new(0.0, r * co, r * s));
        }
    };
    let mut out = Vec::new();
    if let Some(c) = shape.as_cuboid() {
        let h = c.half_extents;
        for i in 0..8 {
            let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
            let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
            let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
            out.push(Vector::new(sx * h.x, sy * h.y, sz * h.z));
        }
    } else if let Some(c) = shape.as_capsule() {
        sphere(c.segment.a, c.radius, &mut out);
        sphere(c.segment.b, c.radius, &mut out);
    } else if let Some(b) = shape.as_ball() {
        sphere(Vector::ZERO, b.radius, &mut out);
    } else if let Some(c) = shape.as_cylinder() {
        for i in 0..16 {
            let a = i as f32 * std::f32::consts::TAU / 16.0;
            let (s, co) = a.sin_cos();
            for y in [-c.half_height, c.half_height] {
                out.push(Vector::new(c.radius * co, y, c.radius * s));
            }
        }
    }
    out
}

/// Andrew's monotone chain.
fn convex_hull(mut p: Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    p.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f32; 2], a: [f32; 2], b: [f32; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f32; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f32; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

fn classify(scene: &Scene, handle: ColliderHandle, collider: &Collider) -> Part {
    if handle == scene.table {
        Part::Table
    } else if handle == scene.target {
        Part::Target
    } else if handle == scene.cube.1 {
        Part::Cube
    } else if scene.stick.is_some_and(|s| s.1 == handle) {
        Part::Stick
    } else if let Some(k) = scene.pad_sensors.iter().position(|&p| p == handle) {
        let object_touch = |o: ColliderHandle| scene.pad_contacts(o)[k];
        Part::Pad {
            touching: object_touch(scene.cube.1) || scene.stick.is_some_and(|s| object_touch(s.1)),
        }
    } else if collider
        .parent()
        .is_some_and(|b| b == scene.link_bodies[6] || scene.finger_bodies.contains(&b))
    {
        Part::Gripper
    } else {
        Part::Arm
    }
}

/// Draws one view: `axes` picks the world axes (horizontal, vertical) and `depth` the
/// axis pointing towards the viewer.
fn draw_view(scene: &Scene, axes: (usize, usize), vertical: [f32; 2], depth: usize) -> Pixmap {
    let mut pm = Pixmap::new(VIEW_PX, VIEW_PX).expect("non-zero size");
    pm.fill(Color::from_rgba8(250, 250, 252, 255));
    let scale = VIEW_PX as f32 / (WINDOW[1] - WINDOW[0]);
    let to_px = |p: Vector| {
        let a = p.to_array();
        [
            (a[axes.0] - WINDOW[0]) * scale,
            (vertical[1] - a[axes.1]) * scale,
        ]
    };
    let mut items: Vec<(f32, Part, Vec<[f32; 2]>)> = Vec::new();
    for (handle, collider) in scene.world.colliders.iter() {
        let part = classify(scene, handle, collider);
        let pose = collider.position();
        let pts: Vec<Vector> = samples(collider.shape())
            .into_iter()
            .map(|p| pose.transform_point(p))
            .collect();
        if pts.is_empty() {
            continue;
        }
        let d = pts.iter().map(|p| p.to_array()[depth]).sum::<f32>() / pts.len() as f32;
        // Sensors and the target are drawn on top so they stay visible.
        let order = match part {
            Part::Pad { .. } | Part::Target => f32::MAX,
            _ => d,
        };
        items.push((
            order,
            part,
            convex_hull(pts.into_iter().map(to_px).collect()),
        ));
    }
    items.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
    let mut outline = Paint::default();
    outline.set_color_rgba8(30, 30, 40, 160);
    outline.anti_alias = true;
    let stroke = Stroke {
        width: 1.0,
        ..Stroke::default()
    };
    for (_, part, hull) in items {
        let mut pb = PathBuilder::new();
        for (i, p) in hull.iter().enumerate() {
            if i == 0 {
                pb.move_to(p[0], p[1]);
            } else {
                pb.line_to(p[0], p[1]);
            }
        }
        pb.close();
        if let Some(path) = pb.finish() {
            let mut paint = Paint::default();
            paint.set_color(part.color());
            paint.anti_alias = true;
            pm.fill_path(
                &path,
                &paint,
                FillRule::Winding,
                Transform::identity(),
                None,
            );
            pm.stroke_path(&path, &outline, &stroke, Transform::identity(), None);
        }
    }
    pm
}

/// The side (x-z) and top (x-y) views side by side, with a thin frame.
pub fn snapshot(scene: &Scene) -> Pixmap {
    let side = draw_view(scene, (0, 2), SIDE_Z, 1);
    // Top view: vertical axis is y, seen from above (depth along z).
    let top = draw_view(scene, (0, 1), TOP_Y, 2);
    let mut out = Pixmap::new(2 * VIEW_PX + 3, VIEW_PX + 2).expect("non-zero size");
    out.fill(Color::from_rgba8(90, 90, 100, 255));
    let paint = PixmapPaint::default();
    out.draw_pixmap(1, 1, side.as_ref(), &paint, Transform::identity(), None);
    out.draw_pixmap(
        VIEW_PX as i32 + 2,
        1,
        top.as_ref(),
        &paint,
        Transform::identity(),
        None,
    );
    out
}

/// Frames laid out in a grid of `columns`, each with a progress bar along its top edge
/// showing how far into the episode it was taken (`fraction` in [0, 1]).
pub fn strip(frames: &[(f32, Pixmap)], columns: usize) -> Option<Pixmap> {
    let first = &frames.first()?.1;
    let (w, h) = (first.width(), first.height());
    let columns = columns.clamp(1, frames.len());
    let rows = frames.len().div_ceil(columns);
    let mut out = Pixmap::new(w * columns as u32, h * rows as u32)?;
    out.fill(Color::WHITE);
    let mut bar = Paint::default();
    bar.set_color_rgba8(40, 90, 200, 255);
    for (i, (fraction, frame)) in frames.iter().enumerate() {
        let x = (i % columns) as u32 * w;
        let y = (i / columns) as u32 * h;
        out.draw_pixmap(
            x as i32,
            y as i32,
            frame.as_ref(),
            &PixmapPaint::default(),
            Transform::identity(),
            None,
        );
        if let Some(r) = Rect::from_xywh(x as f32, y as f32, (w as f32 * fraction).max(1.0), 4.0) {
            out.fill_rect(r, &bar, Transform::identity(), None);
        }
    }
    Some(out)
}

/// 3x5 glyphs (one row per entry, bit 2 = left column) for the frame labels.
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        's' => [3, 4, 2, 1, 6],
        't' => [2, 7, 2, 2, 3],
        'e' => [7, 4, 6, 4, 7],
        'p' => [6, 5, 6, 4, 4],
        _ => return None,
    })
}

/// Writes `text` (digits and the letters of "step") at (x, y) in blocks of `scale` pixels,
/// on a white box so it reads on any background.
pub fn label(pm: &mut Pixmap, text: &str, x: f32, y: f32, scale: f32) {
    let mut ink = Paint::default();
    ink.set_color_rgba8(20, 20, 30, 255);
    let mut back = Paint::default();
    back.set_color_rgba8(255, 255, 255, 220);
    let width = text.chars().count() as f32 * 4.0 * scale + scale;
    if let Some(r) = Rect::from_xywh(x - scale, y - scale, width, 7.0 * scale) {
        pm.fill_rect(r, &back, Transform::identity(), None);
    }
    for (i, c) in text.chars().enumerate() {
        let Some(rows) = glyph(c) else { continue };
        let x0 = x + i as f32 * 4.0 * scale;
        for (row, bits) in rows.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    let r = Rect::from_xywh(
                        x0 + col as f32 * scale,
                        y + row as f32 * scale,
                        scale,
                        scale,
                    );
                    if let Some(r) = r {
                        pm.fill_rect(r, &ink, Transform::identity(), None);
                    }
                }
            }
        }
    }
}

/// Writes `frames` as an animated GIF looping forever, `delay_ms` per frame (the last
/// one held for a second).
pub fn gif(frames: &[Pixmap], delay_ms: u16, path: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    let first = frames.first().context("no frames")?;
    let (w, h) = (first.width() as u16, first.height() as u16);
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = ::gif::Encoder::new(std::io::BufWriter::new(file), w, h, &[])?;
    enc.set_repeat(::gif::Repeat::Infinite)?;
    for (i, f) in frames.iter().enumerate() {
        let mut rgba = f.data().to_vec();
        let mut frame = ::gif::Frame::from_rgba_speed(w, h, &mut rgba, 10);
        frame.delay = if i + 1 == frames.len() {
            100
        } else {
            delay_ms / 10
        };
        enc.write_frame(&frame)?;
    }
    Ok(())
}
