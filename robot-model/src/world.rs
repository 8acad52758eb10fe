//! The terrain (DESIGN §4): flat ground at height 0 with rectangular holes and, optionally, a
//! cliff edge where the ground ends; below them a floor `drop_m` deep. Read from a TOML data file;
//! [`World::builtin_default`] is the same text as `worlds/default.toml`.

use std::path::Path;

use serde::Deserialize;

/// The built-in default world.
pub const DEFAULT_WORLD_TOML: &str = include_str!("../../worlds/default.toml");

/// Half-extent of the region around the start that must be solid ground (m): the standing feet.
const START_CLEAR_X: f32 = 0.25;
const START_CLEAR_Y: f32 = 0.25;
/// Thickness of the ground slabs (m).
const SLAB_THICKNESS: f32 = 0.1;

/// Why a world file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("cannot read world file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("malformed world file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("invalid world {name}: {message}")]
    Invalid { name: String, message: String },
}

/// The ground plane's extent.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ground {
    pub x_min: f32,
    /// Where the ground ends ahead: the cliff edge if `cliff`.
    pub x_max: f32,
    pub y_min: f32,
    pub y_max: f32,
    /// True if the end of the ground ahead is a cliff the robot must not walk off.
    pub cliff: bool,
    /// Depth of the floor below the holes and beyond the edges (m).
    pub drop_m: f32,
}

/// A rectangular hole in the ground.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hole {
    /// Centre (m).
    pub x: f32,
    pub y: f32,
    /// Extent along x and along y (m).
    pub length: f32,
    pub width: f32,
    /// Depth of its floor below the ground surface (m); without it, the hole goes down to the
    /// world's floor (`ground.drop_m`).
    #[serde(default)]
    pub depth: Option<f32>,
}

impl Hole {
    /// Its extent along x: back and front edge (m).
    pub fn x_range(&self) -> (f32, f32) {
        (self.x - 0.5 * self.length, self.x + 0.5 * self.length)
    }
    /// Its extent along y (m).
    pub fn y_range(&self) -> (f32, f32) {
        (self.y - 0.5 * self.width, self.y + 0.5 * self.width)
    }
    fn contains(&self, x: f32, y: f32) -> bool {
        let (x0, x1) = self.x_range();
        let (y0, y1) = self.y_range();
        x > x0 && x < x1 && y > y0 && y < y1
    }
}

/// A solid axis-aligned box of the terrain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerrainBox {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// A world: the ground, its holes and its cliff.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    pub name: String,
    pub ground: Ground,
    #[serde(default, rename = "hole")]
    pub holes: Vec<Hole>,
}

impl World {
    /// The built-in default world.
    pub fn builtin_default() -> Self {
        Self::parse(DEFAULT_WORLD_TOML, "<built-in default world>").expect("the built-in default world is valid")
    }

    /// Loads a world file, or the built-in default when `path` is `None`.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, WorldError> {
        match path {
            None => Ok(Self::builtin_default()),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| WorldError::Read {
                    path: p.display().to_string(),
                    source,
                })?;
                Self::parse(&text, &p.display().to_string())
            }
        }
    }

    /// Parses and validates a world description; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, WorldError> {
        let world: World = toml::from_str(text).map_err(|e| WorldError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        world.validate()?;
        Ok(world)
    }

    fn invalid(&self, message: String) -> WorldError {
        WorldError::Invalid {
            name: self.name.clone(),
            message,
        }
    }

    fn validate(&self) -> Result<(), WorldError> {
        let g = &self.ground;
        let numbers = [g.x_min, g.x_max, g.y_min, g.y_max, g.drop_m];
        if numbers.iter().any(|v| !v.is_finite()) {
            return Err(self.invalid("ground bounds must be finite numbers".into()));
        }
        if !(g.x_min < -START_CLEAR_X && g.x_max > START_CLEAR_X && g.y_min < -START_CLEAR_Y && g.y_max > START_CLEAR_Y)
        {
            return Err(self.invalid(format!(
                "the ground must extend beyond ±{START_CLEAR_X} m in x and ±{START_CLEAR_Y} m in y around the start"
            )));
        }
        if g.drop_m <= 0.05 {
            return Err(self.invalid(format!("ground.drop_m = {} must be deeper than 0.05 m", g.drop_m)));
        }
        for (i, h) in self.holes.iter().enumerate() {
            if [h.x, h.y, h.length, h.width].iter().any(|v| !v.is_finite()) || h.length <= 0.0 || h.width <= 0.0 {
                return Err(self.invalid(format!(
                    "hole {i} must have finite coordinates and positive length and width"
                )));
            }
            if let Some(d) = h.depth
                && !(d.is_finite() && d > 0.0 && d <= g.drop_m)
            {
                return Err(self.invalid(format!(
                    "hole {i}: depth {d} must be positive and at most ground.drop_m"
                )));
            }
            let (x0, x1) = h.x_range();
            let (y0, y1) = h.y_range();
            if x1 > -START_CLEAR_X && x0 < START_CLEAR_X && y1 > -START_CLEAR_Y && y0 < START_CLEAR_Y {
                return Err(self.invalid(format!("hole {i} lies under the robot's starting stance")));
            }
        }
        Ok(())
    }

    /// x of the cliff edge, if the world has one.
    pub fn cliff_x(&self) -> Option<f32> {
        self.ground.cliff.then_some(self.ground.x_max)
    }

    /// True where (x, y) has no ground at height 0: inside a hole, or beyond the ground's edges.
    pub fn is_hole(&self, x: f32, y: f32) -> bool {
        let g = &self.ground;
        x < g.x_min || x > g.x_max || y < g.y_min || y > g.y_max || self.holes.iter().any(|h| h.contains(x, y))
    }

    /// Horizontal distance (m) from (x, y) to the nearest place without ground at height 0: the
    /// nearest hole, or the nearest edge of the ground (the cliff edge among them); 0 where
    /// [`Self::is_hole`] holds (and on a hole's rim).
    pub fn distance_to_drop(&self, x: f32, y: f32) -> f32 {
        let g = &self.ground;
        let to_edge = (x - g.x_min)
            .min(g.x_max - x)
            .min(y - g.y_min)
            .min(g.y_max - y)
            .max(0.0);
        self.holes.iter().fold(to_edge, |nearest, h| {
            let (x0, x1) = h.x_range();
            let (y0, y1) = h.y_range();
            let dx = (x0 - x).max(x - x1).max(0.0);
            let dy = (y0 - y).max(y - y1).max(0.0);
            nearest.min(dx.hypot(dy))
        })
    }

    /// The solid boxes of the terrain: ground slabs (top face at z = 0) that leave the holes
    /// open, and the floor below at `-drop_m`.
    pub fn terrain_boxes(&self) -> Vec<TerrainBox> {
        let g = &self.ground;
        let mut xs = vec![g.x_min, g.x_max];
        for h in &self.holes {
            let (x0, x1) = h.x_range();
            xs.extend([x0.clamp(g.x_min, g.x_max), x1.clamp(g.x_min, g.x_max)]);
        }
        xs.sort_by(f32::total_cmp);
        xs.dedup();
        let mut boxes = Vec::new();
        for pair in xs.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if b - a < 1e-6 {
                continue;
            }
            let mid = 0.5 * (a + b);
            // The y-intervals of the holes that span this x-slab, merged.
            let mut gaps: Vec<(f32, f32)> = self
                .holes
                .iter()
                .filter(|h| {
                    let (x0, x1) = h.x_range();
                    x0 < mid && x1 > mid
                })
                .map(|h| h.y_range())
                .collect();
            gaps.sort_by(|p, q| p.0.total_cmp(&q.0));
            let mut y = g.y_min;
            for (y0, y1) in gaps {
                if y0 > y {
                    boxes.push(TerrainBox {
                        min: [a, y, -SLAB_THICKNESS],
                        max: [b, y0.min(g.y_max), 0.0],
                    });
                }
                y = y.max(y1);
            }
            if y < g.y_max {
                boxes.push(TerrainBox {
                    min: [a, y, -SLAB_THICKNESS],
                    max: [b, g.y_max, 0.0],
                });
            }
        }
        for h in &self.holes {
            if let Some(depth) = h.depth {
                let (x0, x1) = h.x_range();
                let (y0, y1) = h.y_range();
                boxes.push(TerrainBox {
                    min: [x0, y0, -depth - SLAB_THICKNESS],
                    max: [x1, y1, -depth],
                });
            }
        }
        let floor_margin = 5.0;
        boxes.push(TerrainBox {
            min: [
                g.x_min - floor_margin,
                g.y_min - floor_margin,
                -g.drop_m - SLAB_THICKNESS,
            ],
            max: [g.x_max + floor_margin, g.y_max + floor_margin, -g.drop_m],
        });
        boxes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_default_has_holes_and_a_cliff() {
        let w = World::builtin_default();
        assert_eq!(w.name, "default");
        assert!(w.cliff_x().is_some());
        assert!(w.holes.len() >= 2);
        for h in &w.holes {
            assert!(w.is_hole(h.x, h.y));
        }
        assert!(!w.is_hole(0.0, 0.18));
        assert!(w.is_hole(w.ground.x_max + 0.01, 0.0));
    }

    #[test]
    fn the_terrain_boxes_cover_the_ground_but_not_the_holes() {
        let w = World::builtin_default();
        let boxes = w.terrain_boxes();
        let solid = |x: f32, y: f32| {
            boxes
                .iter()
                .any(|b| b.max[2] == 0.0 && x > b.min[0] && x < b.max[0] && y > b.min[1] && y < b.max[1])
        };
        for i in 0..200 {
            for j in 0..50 {
                let x = w.ground.x_min + 0.013 + i as f32 * 0.0139;
                let y = w.ground.y_min + 0.011 + j as f32 * 0.0277;
                assert_eq!(solid(x, y), !w.is_hole(x, y), "at ({x}, {y})");
            }
        }
    }

    #[test]
    fn the_distance_to_a_drop_is_zero_over_one_and_grows_away_from_it() {
        let w = World::builtin_default();
        let hole = &w.holes[0];
        assert_eq!(w.distance_to_drop(hole.x, hole.y), 0.0);
        // Beside the hole along x (its length is 3 cm): 1 cm beyond its rim.
        let beside = w.distance_to_drop(hole.x + 0.5 * hole.length + 0.01, hole.y);
        assert!((beside - 0.01).abs() < 1e-5, "{beside}");
        // Off a corner: the diagonal.
        let corner = w.distance_to_drop(hole.x + 0.5 * hole.length + 0.03, hole.y + 0.5 * hole.width + 0.04);
        assert!((corner - 0.05).abs() < 1e-5, "{corner}");
        // The cliff edge, and beyond it.
        let edge = w.cliff_x().unwrap();
        assert!((w.distance_to_drop(edge - 0.02, 0.0) - 0.02).abs() < 1e-5);
        assert_eq!(w.distance_to_drop(edge + 0.1, 0.0), 0.0);
        // Open ground at the start is far from every drop; a drop agrees with `is_hole`.
        assert!(w.distance_to_drop(0.0, 0.18) > 0.3);
        for (x, y) in [(0.0, 0.18), (hole.x, hole.y), (edge + 0.01, 0.0), (1.0, -0.18)] {
            assert_eq!(w.is_hole(x, y), w.distance_to_drop(x, y) == 0.0, "at ({x}, {y})");
        }
    }

    #[test]
    fn a_malformed_world_names_the_problem() {
        let err = World::parse("name = 'x'\n[ground]\nx_min = 0\n", "w.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("w.toml") && err.contains("missing field"), "{err}");
        let text = DEFAULT_WORLD_TOML.replace("x = 0.65", "x = 0.05");
        let err = World::parse(&text, "w.toml").unwrap_err().to_string();
        assert!(err.contains("hole 0") && err.contains("starting stance"), "{err}");
        let err = World::parse(&format!("{DEFAULT_WORLD_TOML}\nwobble = 1\n"), "w.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("wobble"), "{err}");
    }
}
