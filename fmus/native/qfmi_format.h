/* qfmi_format.h: floats formatted as Python formats them, for the messages of the native blocks.
 *
 * The native FMUs' error messages must be the pythonfmu FMUs' texts, which Python composes
 * with f-strings: "{x}" is repr(x) (the shortest text that reads back as x), "{x:.6g}" is
 * C's %.6g except for non-finite values (Python writes "nan", "inf", "-inf", never "-nan").
 * Each function writes at most size bytes (always NUL-terminated) and returns buffer.
 * qfmi_fail fills in a block hook's error (qfmi_block.h).
 */
#ifndef QFMI_FORMAT_H
#define QFMI_FORMAT_H

#include <stddef.h>

#include "qfmi_block.h"

/* repr(x) of a Python float: "0.1", "1e-05", "1e+16", "-0.0", "nan", "inf" (at most 25 chars) */
char *qfmi_repr(char *buffer, size_t size, double x);
/* format(x, ".<precision>g") of a Python float */
char *qfmi_format_g(char *buffer, size_t size, double x, int precision);

/* Fill in a hook's error (kind: enum qfmi_error_kind; condition: "" for none; the message is
 * printf-formatted, truncated to QFMI_MESSAGE_SIZE) and return 1, a failing hook's result. */
int qfmi_fail(qfmi_error *error, int kind, const char *condition, const char *format, ...);

#endif
