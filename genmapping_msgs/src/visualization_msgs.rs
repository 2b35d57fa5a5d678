//! `visualization_msgs`: rviz markers (Humble/Jazzy field list).

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Duration;
use crate::geometry_msgs::{Point, Pose, Vector3};
use crate::sensor_msgs::CompressedImage;
use crate::std_msgs::{ColorRGBA, Header};

/// `visualization_msgs/UVCoordinate`: a texture coordinate of a marker vertex.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// Horizontal texture coordinate.
    pub u: f32,
    /// Vertical texture coordinate.
    pub v: f32,
}

/// `visualization_msgs/MeshFile`: a mesh sent inline instead of by resource URI.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name, whose extension tells the mesh format.
    pub filename: String,
    /// The file's bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker`: one shape for rviz.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame of the pose and points.
    pub header: Header,
    /// Namespace; (ns, id) identifies the marker.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape: one of the type constants (`ARROW` ... `ARROW_STRIP`).
    pub r#type: i32,
    /// `ADD`/`MODIFY`, `DELETE` or `DELETEALL`.
    pub action: i32,
    /// Pose of the marker.
    pub pose: Pose,
    /// Size; its meaning depends on the type.
    pub scale: Vector3,
    /// Colour of the whole marker.
    pub color: ColorRGBA,
    /// How long the marker lives (0 is forever).
    pub lifetime: Duration,
    /// Whether the marker moves with its frame.
    pub frame_locked: bool,
    /// Vertices of line, list and points types.
    pub points: Vec<Point>,
    /// Per-vertex colours (empty, or as many as `points`).
    pub colors: Vec<ColorRGBA>,
    /// URI of a texture image.
    pub texture_resource: String,
    /// Inline texture image.
    pub texture: CompressedImage,
    /// Texture coordinates, one per vertex.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text of `TEXT_VIEW_FACING` markers.
    pub text: String,
    /// URI of the mesh of `MESH_RESOURCE` markers.
    pub mesh_resource: String,
    /// Inline mesh of `MESH_RESOURCE` markers.
    pub mesh_file: MeshFile,
    /// Whether a mesh uses its own materials.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// Type: an arrow.
    pub const ARROW: i32 = 0;
    /// Type: a box.
    pub const CUBE: i32 = 1;
    /// Type: a sphere.
    pub const SPHERE: i32 = 2;
    /// Type: a cylinder.
    pub const CYLINDER: i32 = 3;
    /// Type: a polyline through `points`.
    pub const LINE_STRIP: i32 = 4;
    /// Type: a segment for each pair of `points`.
    pub const LINE_LIST: i32 = 5;
    /// Type: a box at each point.
    pub const CUBE_LIST: i32 = 6;
    /// Type: a sphere at each point.
    pub const SPHERE_LIST: i32 = 7;
    /// Type: a square dot at each point.
    pub const POINTS: i32 = 8;
    /// Type: text facing the camera.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Type: a mesh.
    pub const MESH_RESOURCE: i32 = 10;
    /// Type: a triangle for each three `points`.
    pub const TRIANGLE_LIST: i32 = 11;
    /// Type: arrows along `points`.
    pub const ARROW_STRIP: i32 = 12;
    /// Action: add or replace.
    pub const ADD: i32 = 0;
    /// Action: same as `ADD`.
    pub const MODIFY: i32 = 0;
    /// Action: delete this (ns, id).
    pub const DELETE: i32 = 2;
    /// Action: delete all markers (of this namespace, if given).
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/MarkerArray`: several markers at once.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

crate::ros_message!(
    UVCoordinate => "visualization_msgs/msg/UVCoordinate",
    MeshFile => "visualization_msgs/msg/MeshFile",
    Marker => "visualization_msgs/msg/Marker",
    MarkerArray => "visualization_msgs/msg/MarkerArray",
);
