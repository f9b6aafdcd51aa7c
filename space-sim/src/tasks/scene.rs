//! Scene pieces shared by the tasks: square containers (cups, bowls) made of
//! fixed boxes.

use nalgebra::Vector3;
use space_core::Pose;

use crate::rapier::Fixture;

/// A square, open-topped container of fixed boxes standing on the table: a
/// floor slab and four walls on it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Container {
    /// Inner edge length (square), m.
    pub inner: f64,
    /// Wall thickness, m.
    pub wall: f64,
    /// Wall height above the floor's top, m.
    pub height: f64,
    /// Floor thickness, m.
    pub floor: f64,
    /// Friction of its surfaces.
    pub friction: f64,
}

impl Container {
    /// Height of the floor's top surface above the table, m.
    pub(crate) fn floor_top(&self) -> f64 {
        self.floor
    }

    /// Height of the rim above the table, m.
    pub(crate) fn rim(&self) -> f64 {
        self.floor + self.height
    }

    fn sizes(&self) -> [Vector3<f64>; 5] {
        let outer = self.inner + 2.0 * self.wall;
        [
            Vector3::new(outer, outer, self.floor),
            Vector3::new(outer, self.wall, self.height),
            Vector3::new(outer, self.wall, self.height),
            Vector3::new(self.wall, self.inner, self.height),
            Vector3::new(self.wall, self.inner, self.height),
        ]
    }

    /// The five fixtures (floor, walls at −y, +y, −x, +x), at the origin.
    pub(crate) fn fixtures(&self, name: &str) -> Vec<Fixture> {
        let names = ["floor", "wall-y-", "wall-y+", "wall-x-", "wall-x+"];
        self.sizes()
            .iter()
            .zip(names)
            .map(|(s, n)| Fixture {
                name: format!("{name}-{n}"),
                size: *s,
                friction: self.friction,
                ..Default::default()
            })
            .collect()
    }

    /// Poses of the five fixtures for the container centred at `(x, y)` on
    /// the table (axis-aligned).
    pub(crate) fn poses(&self, x: f64, y: f64) -> Vec<Pose> {
        let off = self.inner / 2.0 + self.wall / 2.0;
        let wz = self.floor + self.height / 2.0;
        [
            Vector3::new(0.0, 0.0, self.floor / 2.0),
            Vector3::new(0.0, -off, wz),
            Vector3::new(0.0, off, wz),
            Vector3::new(-off, 0.0, wz),
            Vector3::new(off, 0.0, wz),
        ]
        .iter()
        .map(|c| {
            Pose::new(
                Vector3::new(x, y, 0.0) + c,
                nalgebra::UnitQuaternion::identity(),
            )
        })
        .collect()
    }

    /// Whether `p` (base frame) is inside the container's inner volume
    /// shrunk by `margin` horizontally and below `rim() + above`.
    pub(crate) fn contains(
        &self,
        centre: &Vector3<f64>,
        p: &Vector3<f64>,
        margin: f64,
        above: f64,
    ) -> bool {
        let h = self.inner / 2.0 - margin;
        (p.x - centre.x).abs() <= h
            && (p.y - centre.y).abs() <= h
            && p.z >= self.floor_top() - 0.005
            && p.z <= self.rim() + above
    }
}
