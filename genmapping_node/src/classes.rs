//! The map classes, the one vocabulary of grids, elements, markers, losses and reports: ids,
//! names, colours, the priority where elements overlap, and the per-cell argmax.

use serde::{Deserialize, Serialize};

/// Number of classes of a map grid, background included.
pub const NUM_CLASSES: usize = 4;

/// The class id of cells where no element is.
pub const BACKGROUND: u8 = 0;

/// Class names by id, background first: topics, marker namespaces, reports.
pub const CLASS_NAMES: [&str; NUM_CLASSES] = ["background", "divider", "ped_crossing", "boundary"];

/// Names of the element classes (ids 1 to 3), the classes IoU and AP are reported over.
pub const ELEMENT_CLASS_NAMES: [&str; NUM_CLASSES - 1] =
    [CLASS_NAMES[1], CLASS_NAMES[2], CLASS_NAMES[3]];

/// Colours by class id (sRGB, 8 bits): background black, divider amber, crossing blue,
/// boundary red. Pictures and rviz markers use the same ones.
pub const CLASS_COLORS: [[u8; 3]; NUM_CLASSES] =
    [[0, 0, 0], [255, 200, 0], [0, 160, 255], [255, 40, 40]];

/// The colour of ids that name no class (unlabelled cells, a foreign id on a marker).
pub const UNKNOWN_COLOR: [u8; 3] = [90, 90, 90];

/// A class of map element (every class but background).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ElementClass {
    /// Lane divider (class 1).
    Divider,
    /// Pedestrian crossing (class 2), drawn as its outline.
    PedCrossing,
    /// Road boundary, the curb line (class 3).
    Boundary,
}

impl ElementClass {
    /// Every element class in drawing order, lowest priority first: where elements overlap in
    /// a grid, boundary wins over ped_crossing, which wins over divider.
    pub const BY_PRIORITY: [Self; 3] = [Self::Divider, Self::PedCrossing, Self::Boundary];

    /// The class id in grids and messages.
    pub fn id(self) -> u8 {
        match self {
            Self::Divider => 1,
            Self::PedCrossing => 2,
            Self::Boundary => 3,
        }
    }

    /// The class of an id, `None` for background and ids that name no class.
    pub fn from_id(id: u8) -> Option<Self> {
        match id {
            1 => Some(Self::Divider),
            2 => Some(Self::PedCrossing),
            3 => Some(Self::Boundary),
            _ => None,
        }
    }

    /// The class of a name in [`CLASS_NAMES`], `None` for background and unknown names.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::BY_PRIORITY.into_iter().find(|c| c.name() == name)
    }

    /// The class name used everywhere (`divider`, `ped_crossing`, `boundary`).
    pub fn name(self) -> &'static str {
        CLASS_NAMES[usize::from(self.id())]
    }

    /// The index of the class among the element classes (0 to 2), as reports order them.
    pub fn index(self) -> usize {
        usize::from(self.id()) - 1
    }
}

/// The name of a class id, `"unknown"` for ids that name no class.
pub fn class_name(id: u8) -> &'static str {
    CLASS_NAMES
        .get(usize::from(id))
        .copied()
        .unwrap_or("unknown")
}

/// The colour of a class id, [`UNKNOWN_COLOR`] for ids that name no class.
pub fn class_color(id: u8) -> [u8; 3] {
    CLASS_COLORS
        .get(usize::from(id))
        .copied()
        .unwrap_or(UNKNOWN_COLOR)
}

/// Per-cell argmax of `[classes, n]` scores (probabilities or logits); ties keep the lower
/// class, so equal inputs give equal maps everywhere.
pub fn argmax(probs: &[f32], classes: usize, n: usize) -> Vec<u8> {
    (0..n)
        .map(|i| {
            let mut best = 0usize;
            for c in 1..classes {
                if probs[c * n + i] > probs[best * n + i] {
                    best = c;
                }
            }
            best as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_names_and_order_agree() {
        for (k, c) in ElementClass::BY_PRIORITY.into_iter().enumerate() {
            assert_eq!(c.index(), k);
            assert_eq!(ElementClass::from_id(c.id()), Some(c));
            assert_eq!(ElementClass::from_name(c.name()), Some(c));
            assert_eq!(ELEMENT_CLASS_NAMES[k], c.name());
        }
        assert_eq!(ElementClass::from_id(BACKGROUND), None);
        assert_eq!(ElementClass::from_name("background"), None);
        assert_eq!(class_name(9), "unknown");
        assert_eq!(class_color(9), UNKNOWN_COLOR);
        assert_eq!(class_color(3), [255, 40, 40]);
    }

    #[test]
    fn argmax_takes_the_largest_and_ties_keep_the_lower_class() {
        // Two cells, three classes: cell 0 ties classes 0 and 2, cell 1 prefers class 1.
        let probs = [0.4, 0.1, 0.2, 0.8, 0.4, 0.1];
        assert_eq!(argmax(&probs, 3, 2), vec![0, 1]);
    }
}
