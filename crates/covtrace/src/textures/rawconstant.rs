//! `rawconstant`: one value everywhere, used as given (no color conversion), as Mitsuba 3's
//! plugin of that name (e.g. a constant normal map). Parameters: `value` (float, or a vector of
//! three components; an rgb is taken as its three numbers).
use super::Texture;
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{rgb, Color};
use crate::scene::props::{Node, Value};

#[derive(Debug)]
pub struct RawConstant(pub Color);

impl Texture for RawConstant {
    fn eval(&self, _si: &SurfaceInteraction) -> Color {
        self.0
    }
    fn mean(&self) -> Color {
        self.0
    }
}

pub fn load(node: &Node) -> Result<RawConstant> {
    let Some(p) = node.get("value") else {
        return Err(Error::at(&node.loc, format!("{}: missing parameter 'value' (float or vector)", node.describe())));
    };
    let v = match &p.value {
        Value::Float(v) => [*v; 3],
        Value::Integer(v) => [*v as f64; 3],
        Value::Vector(v) | Value::Point(v) | Value::Color(v) => *v,
        other => {
            return Err(Error::at(
                &p.loc,
                format!("{}: parameter 'value' has type {}, expected float or vector", node.describe(), other.type_name()),
            ))
        }
    };
    node.check_all_used(&["value"])?;
    Ok(RawConstant(rgb(v[0] as f32, v[1] as f32, v[2] as f32)))
}

#[cfg(test)]
mod tests {
    use crate::scene::load_str;

    #[test]
    fn loads_floats_and_vectors_and_rejects_other_types() {
        let scene = |tex: &str| {
            format!(
                r#"<scene version="3.0.0"><shape type="sphere"><bsdf type="normalmap">{tex}<bsdf type="diffuse"/></bsdf></shape></scene>"#
            )
        };
        let p = std::path::Path::new("t.xml");
        for ok in [
            r#"<texture name="normalmap" type="rawconstant"><vector name="value" value="0.5, 0.5, 1.0"/></texture>"#,
            r#"<texture name="normalmap" type="rawconstant"><float name="value" value="0.5"/></texture>"#,
        ] {
            assert!(load_str(&scene(ok), p, &[]).is_ok(), "{ok}");
        }
        let bad = r#"<texture name="normalmap" type="rawconstant"><string name="value" value="x"/></texture>"#;
        let e = load_str(&scene(bad), p, &[]).unwrap_err().to_string();
        assert!(e.contains("'value'") && e.contains("expected float or vector"), "{e}");
        let missing = r#"<texture name="normalmap" type="rawconstant"></texture>"#;
        assert!(load_str(&scene(missing), p, &[]).unwrap_err().to_string().contains("missing parameter 'value'"));
    }
}
