//! A corpus of datasets, good and damaged in the ways lerobot 0.6.1 refuses or misreads them:
//! `dataset check`'s verdict on each is asserted here, and `tests/compat.sh` holds every verdict
//! to lerobot's own (`tests/lerobot_verdict.py`), so the two cannot drift apart. The corpus is
//! left in `target/tmp/it-corpus`, listed in its `cases.json`.

use crate::dataset::{copy_dir, scratch, written};
use arrow_array::{Array, ArrayRef, Float32Array, Float64Array, Int64Array, RecordBatch};
use arrow_schema::{Field, Schema};
use pitlane::data::lerobot::{self, Dataset};
use std::path::Path;
use std::sync::Arc;

const DATA1: &str = "data/chunk-000/file-001.parquet";
const INDEX: &str = "meta/episodes/chunk-000/file-000.parquet";

pub fn read_batch(path: &Path) -> RecordBatch {
    let file = std::fs::File::open(path).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap();
    let batches: Vec<RecordBatch> = reader.map(Result::unwrap).collect();
    arrow_select::concat::concat_batches(&batches[0].schema(), &batches).unwrap()
}

fn write_batch(path: &Path, batch: &RecordBatch) {
    let file = std::fs::File::create(path).unwrap();
    let mut writer = parquet::arrow::ArrowWriter::try_new(file, batch.schema(), None).unwrap();
    writer.write(batch).unwrap();
    writer.close().unwrap();
}

/// Rewrites a parquet file with `column` replaced (or added, or with `None` removed).
pub fn set_column(path: &Path, name: &str, column: Option<ArrayRef>) {
    let batch = read_batch(path);
    let mut fields: Vec<Field> = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    let mut placed = false;
    for (field, old) in batch.schema().fields().iter().zip(batch.columns()) {
        if field.name() == name {
            placed = true;
            if let Some(c) = &column {
                fields.push(Field::new(name, c.data_type().clone(), true));
                columns.push(c.clone());
            }
        } else {
            fields.push(field.as_ref().clone());
            columns.push(old.clone());
        }
    }
    if !placed {
        let c = column.unwrap();
        fields.push(Field::new(name, c.data_type().clone(), true));
        columns.push(c);
    }
    write_batch(path, &RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).unwrap());
}

fn column(path: &Path, name: &str) -> ArrayRef {
    read_batch(path).column_by_name(name).unwrap().clone()
}

fn int64s(path: &Path, name: &str) -> Vec<i64> {
    column(path, name).as_any().downcast_ref::<Int64Array>().unwrap().values().to_vec()
}

fn edit_info(root: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let path = root.join("meta/info.json");
    let mut info: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    edit(&mut info);
    std::fs::write(path, serde_json::to_vec_pretty(&info).unwrap()).unwrap();
}

/// Replaces the first frame's image in `DATA1` with `png`.
fn set_first_image(root: &Path, png: Vec<u8>) {
    use arrow_array::cast::AsArray;
    let path = root.join(DATA1);
    let image = column(&path, "observation.image");
    let image = image.as_struct();
    let bytes = image.column_by_name("bytes").unwrap().as_binary::<i32>();
    let mut b = arrow_array::builder::BinaryBuilder::new();
    for i in 0..bytes.len() {
        b.append_value(if i == 0 { png.as_slice() } else { bytes.value(i) });
    }
    let fields = image.fields().clone();
    let new = arrow_array::StructArray::try_new(fields, vec![Arc::new(b.finish()) as ArrayRef, image.column(1).clone()], None).unwrap();
    set_column(&path, "observation.image", Some(Arc::new(new)));
}

fn png_of(image: image::DynamicImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    image.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

type Damage = Box<dyn Fn(&Path)>;

#[test]
fn the_checker_judges_every_case_of_the_corpus() {
    let good = written("corpus-good");
    let root = scratch("corpus");
    let data1 = |r: &Path| r.join(DATA1);
    // (name, whether lerobot reads it right, the damage)
    let cases: Vec<(&str, bool, Damage)> = vec![
        ("good", true, Box::new(|_| {})),
        (
            "foreign_template",
            true,
            Box::new(|r| {
                std::fs::remove_dir_all(r).unwrap();
                std::fs::create_dir_all(r).unwrap();
                copy_dir(&crate::reference("lerobot-v3-template/minimal"), r);
            }),
        ),
        ("stats_missing", true, Box::new(|r| std::fs::remove_file(r.join("meta/stats.json")).unwrap())),
        (
            "timestamp_float64",
            true,
            Box::new(move |r| {
                let ts = column(&data1(r), "timestamp");
                let ts: Vec<f64> = ts.as_any().downcast_ref::<Float32Array>().unwrap().values().iter().map(|&v| f64::from(v)).collect();
                set_column(&data1(r), "timestamp", Some(Arc::new(Float64Array::from(ts))));
            }),
        ),
        (
            "class_float64",
            true,
            Box::new(move |r| {
                for file in ["data/chunk-000/file-000.parquet", DATA1] {
                    let class: Vec<f64> = int64s(&r.join(file), "action.class").iter().map(|&c| c as f64).collect();
                    set_column(&r.join(file), "action.class", Some(Arc::new(Float64Array::from(class))));
                }
            }),
        ),
        ("fps_zero", false, Box::new(|r| edit_info(r, |i| i["fps"] = 0.into()))),
        ("fps_30", false, Box::new(|r| edit_info(r, |i| i["fps"] = 30.into()))),
        ("fps_string", false, Box::new(|r| edit_info(r, |i| i["fps"] = "50".into()))),
        ("chunks_size_zero", false, Box::new(|r| edit_info(r, |i| i["chunks_size"] = 0.into()))),
        ("total_frames_more", false, Box::new(|r| edit_info(r, |i| i["total_frames"] = 25.into()))),
        ("total_frames_less", false, Box::new(|r| edit_info(r, |i| i["total_frames"] = 15.into()))),
        ("state_shape_6", false, Box::new(|r| edit_info(r, |i| i["features"]["observation.state"]["shape"] = serde_json::json!([6])))),
        ("missing_column", false, Box::new(move |r| set_column(&data1(r), "next.reward", None))),
        ("extra_column", false, Box::new(move |r| set_column(&data1(r), "lap", Some(Arc::new(Int64Array::from(vec![1i64; 8])))))),
        (
            "index_gap",
            false,
            Box::new(move |r| {
                let index: Vec<i64> = int64s(&data1(r), "index").iter().map(|i| i + 1).collect();
                set_column(&data1(r), "index", Some(Arc::new(Int64Array::from(index))));
            }),
        ),
        (
            "frame_index_wrong",
            false,
            Box::new(move |r| {
                let frames: Vec<i64> = (0..8).map(|i| if i == 5 { 7 } else { i }).collect();
                set_column(&data1(r), "frame_index", Some(Arc::new(Int64Array::from(frames))));
            }),
        ),
        (
            "from_index_wrong",
            false,
            Box::new(|r| {
                let path = r.join(INDEX);
                set_column(&path, "dataset_from_index", Some(Arc::new(Int64Array::from(vec![0i64, 11]))));
                set_column(&path, "dataset_to_index", Some(Arc::new(Int64Array::from(vec![12i64, 19]))));
            }),
        ),
        ("tasks_missing", false, Box::new(|r| std::fs::remove_file(r.join("meta/tasks.parquet")).unwrap())),
        ("task_index_out_of_range", false, Box::new(move |r| set_column(&data1(r), "task_index", Some(Arc::new(Int64Array::from(vec![3i64; 8])))))),
        (
            "orphan_data_file",
            false,
            Box::new(|r| {
                std::fs::copy(r.join(DATA1), r.join("data/chunk-000/file-002.parquet")).unwrap();
            }),
        ),
        ("rgba_image", false, Box::new(|r| set_first_image(r, png_of(image::DynamicImage::ImageRgba8(image::RgbaImage::new(96, 96)))))),
        ("small_image", false, Box::new(|r| set_first_image(r, png_of(image::DynamicImage::ImageRgb8(image::RgbImage::new(64, 64)))))),
        (
            "nan_reward",
            false,
            Box::new(move |r| {
                let reward: Vec<f32> = (0..8).map(|i| if i == 2 { f32::NAN } else { 1.0 }).collect();
                set_column(&data1(r), "next.reward", Some(Arc::new(Float32Array::from(reward))));
            }),
        ),
        (
            "truncated_data_file",
            false,
            Box::new(move |r| {
                let bytes = std::fs::read(data1(r)).unwrap();
                std::fs::write(data1(r), &bytes[..bytes.len() / 2]).unwrap();
            }),
        ),
    ];
    let mut listed = Vec::new();
    for (name, readable, damage) in &cases {
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        copy_dir(&good, &dir);
        damage(&dir);
        let report = lerobot::check(&dir);
        assert_eq!(report.errors.is_empty(), *readable, "{name}: {report:?}");
        listed.push(serde_json::json!({"name": name, "root": dir, "pitlane_ok": report.errors.is_empty(), "errors": report.errors}));
    }
    // Pitlane itself reads what it accepts: `dataset info` and training on the float classes.
    let floats = Dataset::open(&root.join("class_float64")).unwrap();
    assert_eq!(floats.class_histogram().unwrap().iter().sum::<u64>(), 20);
    std::fs::write(root.join("cases.json"), serde_json::to_vec_pretty(&listed).unwrap()).unwrap();
}
