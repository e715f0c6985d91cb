//! MAVLink parameter protocol (PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET ->
//! PARAM_VALUE) over a table the flight stack implements.
//!
//! All values travel as `MAV_PARAM_TYPE_REAL32`. Every PARAM_VALUE carries the table's
//! `param_count` and the value's own `param_index`. A PARAM_SET that the table rejects is
//! answered with the current, unchanged value (so the ground station sees the write did not
//! take); a PARAM_SET or PARAM_REQUEST_READ naming an unknown parameter is not answered.

use shared::mavlink::aqwua::{
    MavParamType, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA, PARAM_VALUE_DATA,
};
use shared::mavlink::mavlink_core::types::CharArray;

/// Longest parameter name on the wire, bytes (no terminator when exactly this long).
pub const PARAM_ID_LEN: usize = 16;

/// Why a parameter write was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamError {
    /// No parameter at this index.
    UnknownIndex,
    /// The value is outside the parameter's range (or not finite).
    OutOfRange,
    /// The parameter cannot be changed now (e.g. while armed).
    ReadOnly,
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ParamError::UnknownIndex => "no parameter at this index",
            ParamError::OutOfRange => "value out of the parameter's range",
            ParamError::ReadOnly => "the parameter cannot be changed now",
        })
    }
}

/// The flight stack's parameters, addressed by a dense index `0..count()`.
pub trait ParameterTable {
    /// Number of parameters.
    fn count(&self) -> u16;
    /// Name of parameter `index` (at most [`PARAM_ID_LEN`] ASCII bytes).
    fn name(&self, index: u16) -> Option<&str>;
    /// Current value of parameter `index`.
    fn get(&self, index: u16) -> Option<f32>;
    /// Index of the parameter called `name`.
    fn index_of(&self, name: &str) -> Option<u16>;
    /// Writes parameter `index`; returns the value now in effect.
    fn set(&mut self, index: u16, value: f32) -> Result<f32, ParamError>;
}

/// The parameter name carried in a `param_id` field: up to the first NUL, at most 16 bytes.
pub fn param_name(id: &CharArray<PARAM_ID_LEN>) -> Option<&str> {
    let bytes: &[u8] = &id[..];
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    core::str::from_utf8(bytes.get(..end)?).ok()
}

/// PARAM_VALUE for parameter `index`, or `None` if the table has no such parameter.
pub fn param_value<P: ParameterTable>(table: &P, index: u16) -> Option<PARAM_VALUE_DATA> {
    Some(PARAM_VALUE_DATA {
        param_value: table.get(index)?,
        param_count: table.count(),
        param_index: index,
        param_id: CharArray::from(table.name(index)?),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// Parameter protocol server: answers requests immediately and streams the full list, a
/// bounded number of values per call of [`ParameterServer::next_streamed`].
#[derive(Debug, Default)]
pub struct ParameterServer {
    next_in_list: Option<u16>,
}

impl ParameterServer {
    /// PARAM_REQUEST_LIST: (re)starts streaming every parameter from index 0.
    pub fn request_list(&mut self) {
        self.next_in_list = Some(0);
    }

    /// True while a list is being streamed.
    pub fn is_streaming(&self) -> bool {
        self.next_in_list.is_some()
    }

    /// The next value of the list being streamed, without advancing.
    pub fn peek_streamed<P: ParameterTable>(&mut self, table: &P) -> Option<PARAM_VALUE_DATA> {
        let index = self.next_in_list?;
        let value = param_value(table, index);
        if value.is_none() {
            self.next_in_list = None;
        }
        value
    }

    /// Marks the value returned by [`ParameterServer::peek_streamed`] as sent.
    pub fn advance_stream<P: ParameterTable>(&mut self, table: &P) {
        self.next_in_list = self
            .next_in_list
            .and_then(|index| index.checked_add(1))
            .filter(|&next| next < table.count());
    }

    /// PARAM_REQUEST_READ: by index, or by name when `param_index` is -1.
    pub fn request_read<P: ParameterTable>(
        &self,
        request: &PARAM_REQUEST_READ_DATA,
        table: &P,
    ) -> Option<PARAM_VALUE_DATA> {
        let index = match u16::try_from(request.param_index) {
            Ok(index) => index,
            Err(_) => table.index_of(param_name(&request.param_id)?)?,
        };
        param_value(table, index)
    }

    /// PARAM_SET: writes the value and answers with the value now in effect.
    pub fn set<P: ParameterTable>(
        &self,
        request: &PARAM_SET_DATA,
        table: &mut P,
    ) -> Option<PARAM_VALUE_DATA> {
        let index = table.index_of(param_name(&request.param_id)?)?;
        // A refused write leaves the old value; the reply below reports it.
        let _refused = table.set(index, request.param_value).err();
        param_value(table, index)
    }
}
