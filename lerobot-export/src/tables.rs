//! The parquet tables of a LeRobot v3 dataset: the frames (`data/`), the episodes
//! (`meta/episodes/`) and the tasks (`meta/tasks.parquet`, its `task` column marked as the
//! pandas index, as LeRobot looks tasks up with `.loc[task]`).

use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{ArrowError, DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::errors::ParquetError;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why a table could not be written.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// Arrow refused the columns (a bug: lengths that differ).
    #[error("building {table}: {source}")]
    Arrow {
        /// The table.
        table: &'static str,
        /// Why.
        source: ArrowError,
    },
    /// Writing failed.
    #[error("writing {path}: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// Why.
        source: ParquetError,
    },
    /// The file could not be created.
    #[error("cannot create {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// The feature holding the gripper command the arm got (0 open, 1 closed).
pub const GRIPPER_COMMAND: &str = "teleop.gripper_command";

/// One frame row.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRow {
    /// `observation.state`.
    pub state: Vec<f32>,
    /// `action`.
    pub action: Vec<f32>,
    /// `teleop.gripper_command`.
    pub gripper_command: f32,
    /// Seconds from the episode's start.
    pub timestamp: f32,
    /// Frame within the episode.
    pub frame_index: i64,
    /// Its episode.
    pub episode_index: i64,
    /// Frame within the dataset.
    pub index: i64,
    /// Its task.
    pub task_index: i64,
}

/// One episode row.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// Its index.
    pub episode_index: i64,
    /// Its task(s).
    pub tasks: Vec<String>,
    /// Frames.
    pub length: i64,
    /// First frame's dataset index.
    pub dataset_from_index: i64,
    /// One past its last frame's dataset index.
    pub dataset_to_index: i64,
    /// Per video key: where the episode lies in the video file, seconds.
    pub videos: Vec<(String, f64, f64)>,
}

fn write(path: &Path, batch: RecordBatch) -> Result<(), TableError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| TableError::Io {
            path: dir.to_owned(),
            source,
        })?;
    }
    let file = std::fs::File::create(path).map_err(|source| TableError::Io {
        path: path.to_owned(),
        source,
    })?;
    let perr = |source| TableError::Parquet {
        path: path.to_owned(),
        source,
    };
    let mut w = ArrowWriter::try_new(file, batch.schema(), None).map_err(perr)?;
    w.write(&batch).map_err(perr)?;
    w.close().map_err(perr)?;
    Ok(())
}

fn vectors(rows: &[Vec<f32>], width: usize) -> Result<FixedSizeListArray, ArrowError> {
    let values = Float32Array::from(rows.iter().flatten().copied().collect::<Vec<f32>>());
    FixedSizeListArray::try_new(
        Arc::new(Field::new("item", DataType::Float32, true)),
        width as i32,
        Arc::new(values),
        None,
    )
}

fn i64s(v: impl Iterator<Item = i64>) -> ArrayRef {
    Arc::new(Int64Array::from(v.collect::<Vec<_>>()))
}

/// Writes the frames table.
pub fn write_frames(path: &Path, rows: &[FrameRow]) -> Result<(), TableError> {
    let arrow = |source| TableError::Arrow {
        table: "data",
        source,
    };
    let sw = rows.first().map_or(0, |r| r.state.len());
    let aw = rows.first().map_or(0, |r| r.action.len());
    let state = vectors(&rows.iter().map(|r| r.state.clone()).collect::<Vec<_>>(), sw).map_err(arrow)?;
    let action = vectors(&rows.iter().map(|r| r.action.clone()).collect::<Vec<_>>(), aw).map_err(arrow)?;
    let list =
        |w: usize| DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, true)), w as i32);
    let schema = Schema::new(vec![
        Field::new("observation.state", list(sw), false),
        Field::new("action", list(aw), false),
        Field::new(GRIPPER_COMMAND, DataType::Float32, false),
        Field::new("timestamp", DataType::Float32, false),
        Field::new("frame_index", DataType::Int64, false),
        Field::new("episode_index", DataType::Int64, false),
        Field::new("index", DataType::Int64, false),
        Field::new("task_index", DataType::Int64, false),
    ]);
    let columns: Vec<ArrayRef> = vec![
        Arc::new(state),
        Arc::new(action),
        Arc::new(Float32Array::from(
            rows.iter().map(|r| r.gripper_command).collect::<Vec<_>>(),
        )),
        Arc::new(Float32Array::from(
            rows.iter().map(|r| r.timestamp).collect::<Vec<_>>(),
        )),
        i64s(rows.iter().map(|r| r.frame_index)),
        i64s(rows.iter().map(|r| r.episode_index)),
        i64s(rows.iter().map(|r| r.index)),
        i64s(rows.iter().map(|r| r.task_index)),
    ];
    let batch = RecordBatch::try_new(Arc::new(schema), columns).map_err(arrow)?;
    write(path, batch)
}

/// Writes the episodes table (every episode in data file 0 of chunk 0, its videos in video
/// file 0 of chunk 0, this table in its own file 0 of chunk 0).
pub fn write_episodes(path: &Path, rows: &[EpisodeRow]) -> Result<(), TableError> {
    let arrow = |source| TableError::Arrow {
        table: "episodes",
        source,
    };
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for r in rows {
        for t in &r.tasks {
            tasks.values().append_value(t);
        }
        tasks.append(true);
    }
    let zeros = || i64s(rows.iter().map(|_| 0));
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, false),
        Field::new(
            "tasks",
            DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))),
            true,
        ),
        Field::new("length", DataType::Int64, false),
        Field::new("data/chunk_index", DataType::Int64, false),
        Field::new("data/file_index", DataType::Int64, false),
        Field::new("dataset_from_index", DataType::Int64, false),
        Field::new("dataset_to_index", DataType::Int64, false),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        i64s(rows.iter().map(|r| r.episode_index)),
        Arc::new(tasks.finish()),
        i64s(rows.iter().map(|r| r.length)),
        zeros(),
        zeros(),
        i64s(rows.iter().map(|r| r.dataset_from_index)),
        i64s(rows.iter().map(|r| r.dataset_to_index)),
    ];
    let keys: Vec<String> = rows
        .first()
        .map(|r| r.videos.iter().map(|(k, _, _)| k.clone()).collect())
        .unwrap_or_default();
    for (i, key) in keys.iter().enumerate() {
        fields.push(Field::new(
            format!("videos/{key}/chunk_index"),
            DataType::Int64,
            false,
        ));
        fields.push(Field::new(
            format!("videos/{key}/file_index"),
            DataType::Int64,
            false,
        ));
        fields.push(Field::new(
            format!("videos/{key}/from_timestamp"),
            DataType::Float64,
            false,
        ));
        fields.push(Field::new(
            format!("videos/{key}/to_timestamp"),
            DataType::Float64,
            false,
        ));
        columns.push(zeros());
        columns.push(zeros());
        columns.push(Arc::new(Float64Array::from(
            rows.iter().map(|r| r.videos[i].1).collect::<Vec<_>>(),
        )));
        columns.push(Arc::new(Float64Array::from(
            rows.iter().map(|r| r.videos[i].2).collect::<Vec<_>>(),
        )));
    }
    fields.push(Field::new("meta/episodes/chunk_index", DataType::Int64, false));
    fields.push(Field::new("meta/episodes/file_index", DataType::Int64, false));
    columns.push(zeros());
    columns.push(zeros());
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).map_err(arrow)?;
    write(path, batch)
}

/// Writes the tasks table, `task` as the pandas index.
pub fn write_tasks(path: &Path, tasks: &[String]) -> Result<(), TableError> {
    let arrow = |source| TableError::Arrow {
        table: "tasks",
        source,
    };
    let pandas = serde_json::json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null},
        ],
        "creator": {"library": "rgbd-teleop", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3",
    });
    let schema = Schema::new_with_metadata(
        vec![
            Field::new("task_index", DataType::Int64, false),
            Field::new("task", DataType::Utf8, false),
        ],
        HashMap::from([("pandas".to_owned(), pandas.to_string())]),
    );
    let batch = RecordBatch::try_new(
        Arc::new(schema),
        vec![
            i64s(0..tasks.len() as i64),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(arrow)?;
    write(path, batch)
}
