//! JSON Schema documents of the two foxglove messages of the 3D scene, in their JSON form
//! (message encoding `json`): `foxglove.FrameTransforms` on `/tf` and `foxglove.SceneUpdate`
//! on `/scene`. Written from the foxglove message-schema reference; they describe the fields
//! the scene uses and allow the rest of each message (docs/live.md).

use serde_json::{Value, json};

/// Schema name of `/tf`.
pub(crate) const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";
/// Schema name of `/scene`.
pub(crate) const SCENE_UPDATE: &str = "foxglove.SceneUpdate";

fn number() -> Value {
    json!({ "type": "number" })
}

fn time(title: &str) -> Value {
    json!({
        "title": title,
        "type": "object",
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
        },
        "required": ["sec", "nsec"]
    })
}

fn xyz(title: &str) -> Value {
    json!({
        "title": title,
        "type": "object",
        "properties": { "x": number(), "y": number(), "z": number() },
        "required": ["x", "y", "z"]
    })
}

fn quaternion() -> Value {
    json!({
        "title": "foxglove.Quaternion",
        "type": "object",
        "properties": { "x": number(), "y": number(), "z": number(), "w": number() },
        "required": ["x", "y", "z", "w"]
    })
}

fn color() -> Value {
    let unit = json!({ "type": "number", "minimum": 0, "maximum": 1 });
    json!({
        "title": "foxglove.Color",
        "type": "object",
        "properties": { "r": unit, "g": unit, "b": unit, "a": unit },
        "required": ["r", "g", "b", "a"]
    })
}

fn pose() -> Value {
    json!({
        "title": "foxglove.Pose",
        "type": "object",
        "properties": { "position": xyz("foxglove.Vector3"), "orientation": quaternion() },
        "required": ["position", "orientation"]
    })
}

fn primitive(title: &str, extra: Value, required: &[&str]) -> Value {
    let mut properties = json!({ "pose": pose(), "color": color() });
    if let (Some(p), Some(e)) = (properties.as_object_mut(), extra.as_object()) {
        p.extend(e.clone());
    }
    let mut req = vec!["pose", "color"];
    req.extend_from_slice(required);
    json!({ "title": title, "type": "object", "properties": properties, "required": req })
}

fn array_of(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

/// The schema of `foxglove.FrameTransforms`: `transforms`, each a `foxglove.FrameTransform`
/// (timestamp, parent and child frame, translation in m, rotation as a quaternion).
pub(crate) fn frame_transforms() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": FRAME_TRANSFORMS,
        "description": "A list of transforms between coordinate frames",
        "type": "object",
        "properties": {
            "transforms": array_of(json!({
                "title": "foxglove.FrameTransform",
                "type": "object",
                "properties": {
                    "timestamp": time("time"),
                    "parent_frame_id": { "type": "string" },
                    "child_frame_id": { "type": "string" },
                    "translation": xyz("foxglove.Vector3"),
                    "rotation": quaternion()
                },
                "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
            }))
        },
        "required": ["transforms"]
    })
}

/// The schema of `foxglove.SceneUpdate`: `deletions` and `entities`, each entity with its
/// frame, id, lifetime and primitives (arrows, cubes, spheres, cylinders, lines; sizes in m).
pub(crate) fn scene_update() -> Value {
    let size = xyz("foxglove.Vector3");
    let point = xyz("foxglove.Point3");
    let entity = json!({
        "title": "foxglove.SceneEntity",
        "type": "object",
        "properties": {
            "timestamp": time("time"),
            "frame_id": { "type": "string" },
            "id": { "type": "string" },
            "lifetime": time("duration"),
            "frame_locked": { "type": "boolean" },
            "metadata": array_of(json!({
                "title": "foxglove.KeyValuePair",
                "type": "object",
                "properties": { "key": { "type": "string" }, "value": { "type": "string" } },
                "required": ["key", "value"]
            })),
            "arrows": array_of(primitive(
                "foxglove.ArrowPrimitive",
                json!({
                    "shaft_length": number(),
                    "shaft_diameter": number(),
                    "head_length": number(),
                    "head_diameter": number()
                }),
                &["shaft_length", "shaft_diameter", "head_length", "head_diameter"],
            )),
            "cubes": array_of(primitive("foxglove.CubePrimitive", json!({ "size": size }), &["size"])),
            "spheres": array_of(primitive("foxglove.SpherePrimitive", json!({ "size": size }), &["size"])),
            "cylinders": array_of(primitive(
                "foxglove.CylinderPrimitive",
                json!({ "size": size, "bottom_scale": number(), "top_scale": number() }),
                &["size", "bottom_scale", "top_scale"],
            )),
            "lines": array_of(primitive(
                "foxglove.LinePrimitive",
                json!({
                    "type": { "type": "integer", "enum": [0, 1, 2], "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST" },
                    "thickness": number(),
                    "scale_invariant": { "type": "boolean" },
                    "points": array_of(point),
                    "colors": array_of(color()),
                    "indices": array_of(json!({ "type": "integer", "minimum": 0 }))
                }),
                &["type", "thickness", "scale_invariant", "points"],
            )),
            "triangles": array_of(json!({ "type": "object" })),
            "texts": array_of(json!({ "type": "object" })),
            "models": array_of(json!({ "type": "object" }))
        },
        "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked"]
    });
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SCENE_UPDATE,
        "description": "An update to the entities of a 3D scene",
        "type": "object",
        "properties": {
            "deletions": array_of(json!({
                "title": "foxglove.SceneEntityDeletion",
                "type": "object",
                "properties": {
                    "timestamp": time("time"),
                    "type": { "type": "integer", "enum": [0, 1], "description": "0 MATCHING_ID, 1 ALL" },
                    "id": { "type": "string" }
                },
                "required": ["timestamp", "type", "id"]
            })),
            "entities": array_of(entity)
        },
        "required": ["deletions", "entities"]
    })
}
