//! Pictures of the environments, drawn as Gymnasium's `rgb_array` renderers draw them
//! (same sizes, scales, shapes and colours; no anti-aliasing), and the toy-text worlds as
//! coloured grids.

use crate::image::{Image, Rgb};
use std::f64::consts::PI;

const WHITE: Rgb = [255, 255, 255];
const BLACK: Rgb = [0, 0, 0];

/// `(x, y)` rotated by `a` radians (pygame's `Vector2.rotate_rad`).
fn rot((x, y): (f64, f64), a: f64) -> (f64, f64) {
    let (s, c) = a.sin_cos();
    (x * c - y * s, x * s + y * c)
}

/// The corners `l, r, t, b` as pygame lists them, rotated by `a` and moved by `at`.
fn rect(l: f64, r: f64, t: f64, b: f64, a: f64, at: (f64, f64)) -> Vec<(f64, f64)> {
    [(l, b), (l, t), (r, t), (r, b)]
        .into_iter()
        .map(|p| {
            let q = rot(p, a);
            (q.0 + at.0, q.1 + at.1)
        })
        .collect()
}

/// CartPole: 600 × 400, a black cart on the track at height 100, the pole (202, 152, 101)
/// at angle θ, the axle (129, 132, 203).
pub fn cartpole(x: f64, theta: f64, x_threshold: f64, length: f64) -> Image {
    let (w, h) = (600usize, 400usize);
    let scale = w as f64 / (2.0 * x_threshold);
    let (polewidth, polelen) = (10.0, scale * 2.0 * length);
    let (cartwidth, cartheight) = (50.0, 30.0);
    let mut img = Image::new(w, h, WHITE);
    let axleoffset = cartheight / 4.0;
    let cartx = x * scale + w as f64 / 2.0;
    let carty = 100.0;
    let (l, r, t, b) = (
        -cartwidth / 2.0,
        cartwidth / 2.0,
        cartheight / 2.0,
        -cartheight / 2.0,
    );
    img.fill_polygon(&rect(l, r, t, b, 0.0, (cartx, carty)), BLACK);
    let (l, r, t, b) = (
        -polewidth / 2.0,
        polewidth / 2.0,
        polelen - polewidth / 2.0,
        -polewidth / 2.0,
    );
    img.fill_polygon(
        &rect(l, r, t, b, -theta, (cartx, carty + axleoffset)),
        [202, 152, 101],
    );
    img.fill_circle(
        cartx,
        carty + axleoffset,
        (polewidth / 2.0).floor(),
        [129, 132, 203],
    );
    img.line((0.0, carty), (w as f64, carty), BLACK);
    img.flip_vertical();
    img
}

/// Acrobot: 500 × 500, the two links (0, 204, 204) from the pivot, joints (204, 204, 0),
/// the target line one link length above the pivot.
pub fn acrobot(theta1: f64, theta2: f64) -> Image {
    let n = 500usize;
    let (l1, l2) = (1.0, 1.0);
    let bound = l1 + l2 + 0.2;
    let scale = n as f64 / (bound * 2.0);
    let offset = n as f64 / 2.0;
    let mut img = Image::new(n, n, WHITE);
    let p1 = (-l1 * theta1.cos() * scale, l1 * theta1.sin() * scale);
    let p2 = (
        p1.0 - l2 * (theta1 + theta2).cos() * scale,
        p1.1 + l2 * (theta1 + theta2).sin() * scale,
    );
    // Gymnasium swaps the columns: (x, y) = (p[1], p[0]).
    let xys = [(0.0, 0.0), (p1.1, p1.0), (p2.1, p2.0)];
    let thetas = [theta1 - PI / 2.0, theta1 + theta2 - PI / 2.0];
    let lens = [l1 * scale, l2 * scale];
    img.line(
        (-2.2 * scale + offset, scale + offset),
        (2.2 * scale + offset, scale + offset),
        BLACK,
    );
    for ((x, y), (th, len)) in xys.iter().zip(thetas.iter().zip(lens)) {
        let at = (x + offset, y + offset);
        img.fill_polygon(
            &rect(0.0, len, 0.1 * scale, -0.1 * scale, *th, at),
            [0, 204, 204],
        );
        img.fill_circle(
            at.0.trunc(),
            at.1.trunc(),
            (0.1 * scale).trunc(),
            [204, 204, 0],
        );
    }
    img.flip_vertical();
    img
}

fn hill(x: f64) -> f64 {
    (3.0 * x).sin() * 0.45 + 0.55
}

/// MountainCar (both): 600 × 400, the hill, the black car tilted with the slope, grey
/// wheels, the flag (204, 204, 0) at `goal`.
pub fn mountain_car(pos: f64, goal: f64) -> Image {
    let (w, h) = (600usize, 400usize);
    let (min, max) = (-1.2, 0.6);
    let scale = w as f64 / (max - min);
    let (carwidth, carheight) = (40.0, 20.0);
    let mut img = Image::new(w, h, WHITE);
    let pts: Vec<(f64, f64)> = (0..100)
        .map(|i| {
            let x = min + (max - min) * i as f64 / 99.0;
            ((x - min) * scale, hill(x) * scale)
        })
        .collect();
    for p in pts.windows(2) {
        img.line(p[0], p[1], BLACK);
    }
    let clearance = 10.0;
    let at = ((pos - min) * scale, clearance + hill(pos) * scale);
    let tilt = (3.0 * pos).cos();
    let (l, r, t, b) = (-carwidth / 2.0, carwidth / 2.0, carheight, 0.0);
    img.fill_polygon(&rect(l, r, t, b, tilt, at), BLACK);
    for c in [(carwidth / 4.0, 0.0), (-carwidth / 4.0, 0.0)] {
        let c = rot(c, tilt);
        img.fill_circle(
            (c.0 + at.0).trunc(),
            (c.1 + at.1).trunc(),
            (carheight / 2.5).trunc(),
            [128, 128, 128],
        );
    }
    let flagx = ((goal - min) * scale).trunc();
    let flagy1 = (hill(goal) * scale).trunc();
    let flagy2 = flagy1 + 50.0;
    img.line((flagx, flagy1), (flagx, flagy2), BLACK);
    img.fill_polygon(
        &[
            (flagx, flagy2),
            (flagx, flagy2 - 10.0),
            (flagx + 25.0, flagy2 - 5.0),
        ],
        [204, 204, 0],
    );
    img.flip_vertical();
    img
}

/// Pendulum: 500 × 500, the rod (204, 77, 77) at angle θ from upright, the black axle
/// (Gymnasium's torque arrow, an image file, is left out).
pub fn pendulum(theta: f64) -> Image {
    let n = 500usize;
    let scale = n as f64 / (2.2 * 2.0);
    let offset = (n / 2) as f64;
    let (len, width) = (scale, 0.2 * scale);
    let mut img = Image::new(n, n, WHITE);
    let a = theta + PI / 2.0;
    let red = [204, 77, 77];
    img.fill_polygon(
        &rect(0.0, len, width / 2.0, -width / 2.0, a, (offset, offset)),
        red,
    );
    img.fill_circle(offset, offset, (width / 2.0).trunc(), red);
    let end = rot((len, 0.0), a);
    img.fill_circle(
        (end.0 + offset).trunc(),
        (end.1 + offset).trunc(),
        (width / 2.0).trunc(),
        red,
    );
    img.fill_circle(offset, offset, (0.05 * scale).trunc(), BLACK);
    img.flip_vertical();
    img
}

/// Side of a toy-text cell in pixels.
const CELL: usize = 64;

fn cell(img: &mut Image, r: usize, c: usize, colour: Rgb) {
    let (x, y) = (c * CELL, r * CELL);
    img.fill_rect((x + 1, y + 1), (x + CELL - 1, y + CELL - 1), colour);
}

fn agent(img: &mut Image, r: usize, c: usize, colour: Rgb) {
    let (x, y) = ((c * CELL + CELL / 2) as f64, (r * CELL + CELL / 2) as f64);
    img.fill_circle(x, y, CELL as f64 / 4.0, colour);
}

/// A FrozenLake map (`S`, `F`, `H`, `G` rows) with the agent in state `s`.
pub fn lake(rows: &[Vec<u8>], s: usize) -> Image {
    let (nr, nc) = (rows.len(), rows.first().map_or(1, Vec::len));
    let mut img = Image::new(nc * CELL, nr * CELL, [90, 90, 90]);
    for (r, row) in rows.iter().enumerate() {
        for (c, ch) in row.iter().enumerate() {
            let colour = match ch {
                b'H' => [30, 40, 90],
                b'G' => [240, 200, 50],
                b'S' => [200, 220, 235],
                _ => [170, 210, 240],
            };
            cell(&mut img, r, c, colour);
        }
    }
    agent(&mut img, s / nc.max(1), s % nc.max(1), [200, 30, 30]);
    img
}

/// CliffWalking's 4 × 12 grid (cliff dark, goal yellow) with the agent in state `s`.
pub fn cliff(s: usize) -> Image {
    let (nr, nc) = (4, 12);
    let mut img = Image::new(nc * CELL, nr * CELL, [90, 90, 90]);
    for r in 0..nr {
        for c in 0..nc {
            let colour = match (r, c) {
                (3, 0) => [200, 220, 235],
                (3, 11) => [240, 200, 50],
                (3, _) => [60, 40, 30],
                _ => [150, 200, 140],
            };
            cell(&mut img, r, c, colour);
        }
    }
    agent(&mut img, s / nc, s % nc, [200, 30, 30]);
    img
}

/// Taxi's 5 × 5 world in state `s`: walls, the four stands (R, G, Y, B), the destination
/// framed in magenta, the passenger (blue) at its stand, the taxi yellow (green with the
/// passenger aboard).
pub fn taxi(s: usize, (map_rows, stands_at): (&[&[u8]; 7], &[(usize, usize); 4])) -> Image {
    let (dest, rest) = (s % 4, s / 4);
    let (pass, rest) = (rest % 5, rest / 5);
    let (col, row) = (rest % 5, rest / 5);
    let mut img = Image::new(5 * CELL, 5 * CELL, [90, 90, 90]);
    for r in 0..5 {
        for c in 0..5 {
            cell(&mut img, r, c, [235, 235, 225]);
        }
    }
    let stand_colours: [Rgb; 4] = [
        [230, 120, 120],
        [120, 200, 120],
        [230, 220, 110],
        [120, 150, 230],
    ];
    for (i, &(r, c)) in stands_at.iter().enumerate() {
        cell(&mut img, r, c, stand_colours[i]);
    }
    let (dr, dc) = stands_at[dest.min(3)];
    let (x, y) = (dc * CELL, dr * CELL);
    for k in 0..4 {
        img.line(
            ((x + k) as f64, (y + k) as f64),
            ((x + CELL - 1 - k) as f64, (y + k) as f64),
            [200, 0, 200],
        );
        img.line(
            ((x + k) as f64, (y + CELL - 1 - k) as f64),
            ((x + CELL - 1 - k) as f64, (y + CELL - 1 - k) as f64),
            [200, 0, 200],
        );
        img.line(
            ((x + k) as f64, (y + k) as f64),
            ((x + k) as f64, (y + CELL - 1 - k) as f64),
            [200, 0, 200],
        );
        img.line(
            ((x + CELL - 1 - k) as f64, (y + k) as f64),
            ((x + CELL - 1 - k) as f64, (y + CELL - 1 - k) as f64),
            [200, 0, 200],
        );
    }
    for r in 0..5 {
        for c in 0..4 {
            if map_rows[r + 1][2 * c + 2] == b'|' {
                let x = (c + 1) * CELL;
                img.fill_rect((x - 3, r * CELL), (x + 3, (r + 1) * CELL), [40, 40, 40]);
            }
        }
    }
    let (px, py) = ((col * CELL) as f64, (row * CELL) as f64);
    let taxi_colour = if pass == 4 {
        [60, 170, 60]
    } else {
        [250, 200, 0]
    };
    let m = (CELL / 5) as f64;
    img.fill_polygon(
        &[
            (px + m, py + 1.5 * m),
            (px + 4.0 * m, py + 1.5 * m),
            (px + 4.0 * m, py + 3.5 * m),
            (px + m, py + 3.5 * m),
        ],
        taxi_colour,
    );
    if pass < 4 {
        let (r, c) = stands_at[pass];
        img.fill_circle(
            (c * CELL + CELL / 2) as f64,
            (r * CELL + CELL / 2) as f64,
            m,
            [30, 60, 200],
        );
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(img: &Image, x: usize, y: usize) -> Rgb {
        img.px[y * img.w + x]
    }

    /// Gymnasium's geometry: scale 600 / 4.8 = 125 px per unit, the cart's top at 100 px
    /// from the bottom, the pole 125 px long above the axle (7.5 px under the top).
    #[test]
    fn cartpole_is_where_gymnasium_draws_it() {
        let img = cartpole(1.0, 0.0, 2.4, 0.5);
        assert_eq!((img.w, img.h), (600, 400));
        let row = |y_from_bottom: usize| 399 - y_from_bottom;
        assert_eq!(
            at(&img, 425, row(95)),
            BLACK,
            "cart centred at 300 + 1.0 · 125"
        );
        assert_eq!(at(&img, 300, row(95)), WHITE, "nothing at the centre");
        assert_eq!(at(&img, 425, row(170)), [202, 152, 101], "the upright pole");
        assert_eq!(
            at(&img, 425, row(240)),
            WHITE,
            "above the pole's tip (232.5)"
        );
        let tilted = cartpole(0.0, 0.3, 2.4, 0.5);
        // The pole leans right for θ > 0: its middle is at x = 300 + sin(0.3) · 70.
        let x = (300.0 + 0.3f64.sin() * 70.0).round() as usize;
        let y = (107.5 + 0.3f64.cos() * 70.0).round() as usize;
        assert_eq!(at(&tilted, x, row(y)), [202, 152, 101]);
    }

    #[test]
    fn pendulum_and_mountain_car_follow_their_state() {
        let up = pendulum(0.0);
        assert_eq!(at(&up, 250, 250 - 80), [204, 77, 77], "θ = 0 points up");
        assert_eq!(at(&up, 250, 250 + 80), WHITE);
        let down = pendulum(PI);
        assert_eq!(at(&down, 250, 250 + 80), [204, 77, 77]);
        // The car at the goal: its body at the flag's x.
        let car = mountain_car(0.5, 0.5);
        let x = ((0.5 + 1.2) * 600.0 / 1.8) as usize;
        let y = 399 - (10.0 + hill(0.5) * 600.0 / 1.8 + 10.0) as usize;
        assert_eq!(at(&car, x, y), BLACK);
    }

    #[test]
    fn toy_text_pictures_mark_the_agent() {
        let rows: Vec<Vec<u8>> = ["SFFF", "FHFH", "FFFH", "HFFG"]
            .iter()
            .map(|r| r.as_bytes().to_vec())
            .collect();
        let img = lake(&rows, 5);
        assert_eq!((img.w, img.h), (256, 256));
        assert_eq!(
            at(&img, 64 + 32, 64 + 32),
            [200, 30, 30],
            "state 5 is row 1, column 1"
        );
        assert_eq!(at(&img, 32, 32), [200, 220, 235], "the start");
        // Taxi state 0: taxi at (0, 0), passenger at R, destination R.
        const MAP: [&[u8]; 7] = [
            b"+---------+",
            b"|R: | : :G|",
            b"| : | : : |",
            b"| : : : : |",
            b"| | : | : |",
            b"|Y| : |B: |",
            b"+---------+",
        ];
        let stands = [(0, 0), (0, 4), (4, 0), (4, 3)];
        let t = taxi(((2 * 5 + 3) * 5 + 4) * 4 + 1, (&MAP, &stands));
        assert_eq!(
            at(&t, 3 * 64 + 32, 2 * 64 + 32),
            [60, 170, 60],
            "taxi at row 2, column 3, loaded"
        );
    }
}
