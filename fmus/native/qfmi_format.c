/* qfmi_format.c: Python's repr() and ".Ng" format of a float in C; see qfmi_format.h. */
#include "qfmi_format.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int non_finite(char *buffer, size_t size, double x)
{
    if (isnan(x)) {
        snprintf(buffer, size, "nan");
        return 1;
    }
    if (isinf(x)) {
        snprintf(buffer, size, x < 0 ? "-inf" : "inf");
        return 1;
    }
    return 0;
}

char *qfmi_format_g(char *buffer, size_t size, double x, int precision)
{
    if (!non_finite(buffer, size, x))
        snprintf(buffer, size, "%.*g", precision, x);
    return buffer;
}

char *qfmi_repr(char *buffer, size_t size, double x)
{
    char sci[40], digits[20], out[48];
    int precision, exponent, n_digits, i, pos = 0;
    const char *mantissa;
    if (non_finite(buffer, size, x))
        return buffer;
    /* the shortest %.<p>e that reads back as x: the digits of Python's repr (David Gay's mode 0) */
    for (precision = 0; precision < 17; precision++) {
        snprintf(sci, sizeof sci, "%.*e", precision, x);
        if (strtod(sci, NULL) == x)
            break;
    }
    mantissa = sci[0] == '-' ? sci + 1 : sci;
    exponent = atoi(strchr(mantissa, 'e') + 1);
    n_digits = 0;
    for (i = 0; mantissa[i] != 'e'; i++)
        if (mantissa[i] != '.')
            digits[n_digits++] = mantissa[i];
    while (n_digits > 1 && digits[n_digits - 1] == '0')
        n_digits--;
    digits[n_digits] = '\0';
    if (sci[0] == '-')
        out[pos++] = '-';
    if (exponent < -4 || exponent >= 16) {
        /* exponential: d[.ddd]e+XX, at least two exponent digits */
        out[pos++] = digits[0];
        if (n_digits > 1) {
            out[pos++] = '.';
            for (i = 1; i < n_digits; i++)
                out[pos++] = digits[i];
        }
        pos += snprintf(out + pos, sizeof out - (size_t)pos, "e%c%02d", exponent < 0 ? '-' : '+',
                        exponent < 0 ? -exponent : exponent);
    } else if (exponent < 0) {
        /* 0.000ddd */
        out[pos++] = '0';
        out[pos++] = '.';
        for (i = -1; i > exponent; i--)
            out[pos++] = '0';
        for (i = 0; i < n_digits; i++)
            out[pos++] = digits[i];
    } else {
        /* ddd.ddd, with ".0" when there is no fraction */
        for (i = 0; i <= exponent; i++)
            out[pos++] = i < n_digits ? digits[i] : '0';
        out[pos++] = '.';
        if (n_digits > exponent + 1)
            for (i = exponent + 1; i < n_digits; i++)
                out[pos++] = digits[i];
        else
            out[pos++] = '0';
    }
    out[pos] = '\0';
    snprintf(buffer, size, "%s", out);
    return buffer;
}

int qfmi_fail(qfmi_error *error, int kind, const char *condition, const char *format, ...)
{
    va_list args;
    error->kind = kind;
    snprintf(error->condition, sizeof error->condition, "%s", condition);
    va_start(args, format);
    vsnprintf(error->message, sizeof error->message, format, args);
    va_end(args);
    return 1;
}
